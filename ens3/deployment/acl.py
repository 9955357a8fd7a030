"""The coordinator's zenoh access control: what each role may send and receive (docs/design.md §5).

Everything not allowed here is denied (``default_permission: deny``). The rules apply at the
coordinator's router to every remote session, matched by its certificate's common name:

* a worker (and a robot-worker) may query ``lease``, ``submit`` and ``status``, hold a
  liveliness token under ``ens3/workers/<its kind>/``, and subscribe to announces;
* an operator may do all a worker may, and also query ``control`` (``ens3 set``,
  ``ens3 transfer``);
* nobody remote may declare a queryable, put an announce or reply to a query: only the
  coordinator's own session serves runs, so a peer holding worker credentials cannot pose
  as a coordinator, and no message reaches a worker except the coordinator's.
"""

from __future__ import annotations

from typing import Any

SERVICE = ("lease", "submit", "status")
RULES: list[dict[str, Any]] = [
    {"id": "ask-service", "messages": ["query"], "flows": ["ingress"],
     "key_exprs": [f"ens3/*/{k}" for k in SERVICE]},
    {"id": "ask-control", "messages": ["query"], "flows": ["ingress"],
     "key_exprs": ["ens3/*/control", "ens3/*/status"]},
    {"id": "hear-announces", "messages": ["declare_subscriber"], "flows": ["ingress"],
     "key_exprs": ["ens3/*/announce"]},
    {"id": "sim-token", "messages": ["liveliness_token"], "flows": ["ingress"],
     "key_exprs": ["ens3/workers/sim/*"]},
    {"id": "robot-token", "messages": ["liveliness_token"], "flows": ["ingress"],
     "key_exprs": ["ens3/workers/robot/*"]},
    {"id": "get-announces", "messages": ["put"], "flows": ["egress"],
     "key_exprs": ["ens3/*/announce"]},
    {"id": "get-service", "messages": ["reply", "declare_queryable"], "flows": ["egress"],
     "key_exprs": [f"ens3/*/{k}" for k in SERVICE]},
    {"id": "get-control", "messages": ["reply", "declare_queryable"], "flows": ["egress"],
     "key_exprs": ["ens3/*/control", "ens3/*/status"]},
]
GRANTS = {
    "worker": ["ask-service", "hear-announces", "sim-token", "get-announces", "get-service"],
    "robot-worker": ["ask-service", "hear-announces", "robot-token", "get-announces",
                     "get-service"],
    "operator": ["ask-service", "ask-control", "hear-announces", "sim-token", "get-announces",
                 "get-service", "get-control"],
}


def access_control(by_role: dict[str, list[str]]) -> dict[str, Any]:
    """The ``access_control`` section for these certificate common names per role. A role
    with nobody in it gets no subject (zenoh reads an empty name list as a wildcard)."""
    subjects, policies = [], []
    for role, names in by_role.items():
        if not names:
            continue
        subjects.append({"id": role, "cert_common_names": sorted(names)})
        policies.append({"id": f"{role}-policy", "rules": GRANTS[role], "subjects": [role]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [{**r, "permission": "allow"} for r in RULES],
        "subjects": subjects,
        "policies": policies,
    }
