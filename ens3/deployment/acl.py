"""The coordinator's zenoh access control: what each identity may send and receive
(docs/design.md §5, docs/deploy.md "Trust model").

Everything not allowed here is denied (``default_permission: deny``). The rules apply at the
coordinator's router to every remote session, matched by its certificate's common name, and
each identity gets rules of its own:

* a worker (and a robot-worker) ``CN`` may query only ``ens3/*/lease/CN`` and
  ``ens3/*/submit/CN`` — so the key of a lease or submit names its sender, which is how the
  coordinator learns who sent it — hold liveliness tokens only under ``ens3/workers/CN/``,
  and subscribe to announces; it may fetch a run's generation manifests
  (``ens3/*/manifest/<sha256>``, ``common.manifest``: content-addressed, the same for every
  worker of the run, so not per identity); it may not ask status or control (it has no business there,
  and a flood of its queries never reaches the coordinator);
* an operator ``CN`` may query only ``ens3/*/status/CN`` and ``ens3/*/control/CN`` (``ens3
  status``, ``ens3 set``, ``ens3 transfer``, the workbench's ``--connect`` with an operator's
  config) — so the coordinator admits each operator's queries at a door of its own
  (``dispatch/admission.py``) — and lease nothing;
* nobody remote may declare a queryable, put an announce or reply to a query: only the
  coordinator's own session serves runs, so a peer holding worker credentials cannot pose
  as a coordinator, and no message reaches a worker except the coordinator's; replies on a
  lease or submit key go only to the identity it names;
* in a mesh (``ens3 deploy add-router``) every router carries these rules for the
  identities attached to it, and trusts the links to the coordinator and the other routers
  of the deployment with all of ``ens3/**``: what arrives over such a link was checked by the
  router its sender attached to, which is the only one that sees the sender's certificate.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

SHARED: list[dict[str, Any]] = [
    {"id": "hear-announces", "messages": ["declare_subscriber"], "flows": ["ingress"],
     "key_exprs": ["ens3/*/announce"]},
    {"id": "get-announces", "messages": ["put"], "flows": ["egress"],
     "key_exprs": ["ens3/*/announce"]},
    {"id": "see-service", "messages": ["declare_queryable"], "flows": ["egress"],
     "key_exprs": ["ens3/*/lease/*", "ens3/*/submit/*"]},
    {"id": "see-queries", "messages": ["declare_queryable"], "flows": ["egress"],
     "key_exprs": ["ens3/*/status/*", "ens3/*/control/*"]},
    {"id": "see-manifests", "messages": ["declare_queryable"], "flows": ["egress"],
     "key_exprs": ["ens3/*/manifest/*"]},
    {"id": "ask-manifests", "messages": ["query"], "flows": ["ingress"],
     "key_exprs": ["ens3/*/manifest/*"]},
    {"id": "get-manifests", "messages": ["reply"], "flows": ["egress"],
     "key_exprs": ["ens3/*/manifest/*"]},
]
GRANTS = {
    "worker": ["hear-announces", "get-announces", "see-service", "see-manifests",
               "ask-manifests", "get-manifests"],
    "operator": ["hear-announces", "get-announces", "see-queries"],
}
GRANTS["robot-worker"] = GRANTS["worker"]


def own_rules(cn: str, role: str = "worker") -> list[dict[str, Any]]:
    """An identity's own key space: a worker's lease and submit keys and its liveliness
    tokens; an operator's status and control doors."""
    if role == "operator":
        doors = [f"ens3/*/status/{cn}", f"ens3/*/control/{cn}"]
        return [
            {"id": f"ask-own.{cn}", "messages": ["query"], "flows": ["ingress"],
             "key_exprs": doors},
            {"id": f"get-own.{cn}", "messages": ["reply"], "flows": ["egress"],
             "key_exprs": doors},
        ]
    return [
        {"id": f"ask-own.{cn}", "messages": ["query"], "flows": ["ingress"],
         "key_exprs": [f"ens3/*/lease/{cn}", f"ens3/*/submit/{cn}"]},
        {"id": f"get-own.{cn}", "messages": ["reply"], "flows": ["egress"],
         "key_exprs": [f"ens3/*/lease/{cn}", f"ens3/*/submit/{cn}"]},
        {"id": f"token.{cn}", "messages": ["liveliness_token"], "flows": ["ingress"],
         "key_exprs": [f"ens3/workers/{cn}/*"]},
    ]


MESH: dict[str, Any] = {"id": "mesh", "messages": ["put", "delete", "declare_subscriber", "query",
                                    "declare_queryable", "reply", "liveliness_token",
                                    "declare_liveliness_subscriber", "liveliness_query"],
        "flows": ["ingress", "egress"], "key_exprs": ["ens3/**"]}


def access_control(by_role: dict[str, list[str]], mesh: Sequence[str] = ()) -> dict[str, Any]:
    """The ``access_control`` section for these certificate common names per role: one
    subject and one policy per identity (zenoh has no per-name key templates), and one for
    the ``mesh`` links (the coordinator's and routers' certificates). A role with nobody in
    it gets no subject (zenoh reads an empty name list as a wildcard)."""
    rules = list(SHARED)
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    if mesh:
        rules.append(MESH)
        subjects.append({"id": "mesh", "cert_common_names": sorted(mesh)})
        policies.append({"id": "policy.mesh", "subjects": ["mesh"], "rules": ["mesh"]})
    for role, names in by_role.items():
        for cn in sorted(names):
            own = own_rules(cn, role)
            rules.extend(own)
            subjects.append({"id": cn, "cert_common_names": [cn]})
            policies.append({"id": f"policy.{cn}", "subjects": [cn],
                             "rules": GRANTS[role] + [r["id"] for r in own]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [{**r, "permission": "allow"} for r in rules],
        "subjects": subjects,
        "policies": policies,
    }
