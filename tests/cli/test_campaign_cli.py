"""ens3 campaign refuses a bad campaign file, or one the DB disagrees with, before it stores
anything: one line ``ens3: error: campaign: …`` naming the problem, exit 2, no DB made, an
existing DB byte for byte as it was. In process (nothing here gets as far as starting a run)."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import sqlite3
from contextlib import closing
from pathlib import Path
from typing import Any

import pytest

from ens3.coordinator.store.sqlite import Store
from tests.campaigndb import CAMPAIGN, build_campaign_db

ARM = '[[arms]]\nname = "a"\nexperiment = "tiny.toml"\n'
BAD_FILES: dict[str, str | tuple[str, ...]] = {
    # campaign file text → what the one line must name
    'name = "b"\nseeds = [1\n': "not valid TOML",
    f'name = "b"\nseeds = [1]\n{ARM}colour = 1\n': "arms.0.colour: Extra inputs",
    'name = "b"\nseeds = [1]\n[[arms]]\nname = "a"\nexperiment = "nope.toml"\n':
        ("arm a: ", "nope.toml: cannot read"),
    f'name = "b"\nseeds = [1]\n{ARM}overrides = {{ task = {{ steps = -5 }} }}\n':
        ("arm a (", "task.steps: Input should be greater than or equal to 1"),
    f'name = "b"\nseeds = [1]\n{ARM}overrides = {{ bogus = 1 }}\n': "bogus: Extra inputs",
    f'name = "b"\nseeds = [1]\n{ARM}overrides = {{ stages = [{{ world = "nowhere" }}] }}\n':
        "arm a: unknown world 'nowhere'",
    f'name = "b"\nseeds = [1]\n{ARM}overrides = {{ module = {{ network = "no.json" }} }}\n':
        ("arm a: module: ", "no.json: cannot read"),
    f'name = "b"\nseeds = [-1]\n{ARM}': "seeds: seeds must be distinct integers",
    f'name = "b"\nseeds = [1, 1]\n{ARM}': "seeds: seeds must be distinct integers",
    f'name = "b"\nseeds = 100000000000000\n{ARM}': "seeds: need 1 to 1000 seeds",
    f'name = "b"\nseeds = [1]\nthreshold = nan\n{ARM}': "threshold: Input should be a finite",
    f'name = "b"\nseeds = [1]\n{ARM}[held_out]\nworlds = ["gone.toml"]\n':
        ("held_out: ", "gone.toml: cannot read"),
}


@pytest.fixture(scope="module")
def campaign_db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The test campaign, run to its end inline (read-only here: copy before use)."""
    return build_campaign_db(tmp_path_factory.mktemp("campaign") / "c.sqlite")


def edit(db: Path, *statements: str) -> None:
    """Change a DB behind ens3's back (committed, closed: nothing left in its WAL)."""
    with closing(sqlite3.connect(db)) as con, con:
        for sql in statements:
            con.execute(sql)


def one_line_error(out: Any, *words: str) -> None:
    assert out.returncode == 2, (out.stdout, out.stderr)
    assert out.stderr.startswith("ens3: error: campaign: ") and out.stderr.count("\n") == 1
    for w in words:
        assert w in out.stderr, out.stderr
    assert "Traceback" not in out.stderr + out.stdout


@pytest.mark.parametrize("text", list(BAD_FILES))
def test_a_bad_campaign_file_stores_nothing(tmp_path: Path, cli: Any, campaign_db: Path,
                                            text: str) -> None:
    """Any bad campaign file (syntax, unknown field, missing experiment, world or module,
    bad override, seeds out of bounds, NaN): one line naming it, exit 2; no DB is made, and
    an existing campaign DB, resumed or not, is left byte for byte as it was."""
    shutil.copy(CAMPAIGN.with_name("tiny.toml"), tmp_path / "tiny.toml")
    (tmp_path / "bad.toml").write_text(text)
    fresh = tmp_path / "fresh.sqlite"
    words = BAD_FILES[text]
    words = (words,) if isinstance(words, str) else words
    one_line_error(cli("campaign", str(tmp_path / "bad.toml"), "--db", str(fresh), "-n", "1"),
                   *words)
    assert list(tmp_path.glob("fresh.sqlite*")) == []
    db = tmp_path / "c.sqlite"
    shutil.copy(campaign_db, db)
    before = db.read_bytes()
    for flags in ([], ["--resume"]):
        one_line_error(cli("campaign", str(tmp_path / "bad.toml"), "--db", str(db), "-n", "1",
                           *flags), *words)
        assert db.read_bytes() == before


DISAGREE = {
    # edit of the campaign file → what the refusal names
    ("threshold = 20.0", "threshold = 30.0"): "threshold differs",
    ("episodes = 2", "episodes = 3"): "held_out differs",
    ("pop_size = 6", "pop_size = 8"): "neat/s3 (run 2) differs",
    ("seeds = [3]", "seeds = [4]"): "run 1 (ens3/s3) in",
    ('name = "tiny-peers"', 'name = "other"'): "holds campaign 'tiny-peers', not 'other'",
}


def test_resume_with_a_file_the_db_disagrees_with_changes_nothing(
        tmp_path: Path, cli: Any, campaign_db: Path) -> None:
    """--resume with a campaign file that no longer describes the DB's campaign (threshold,
    held-out re-test, an arm's experiment, the grid, the name) is refused in one line before
    the DB is written; without --resume a DB holding the campaign is refused; a DB holding
    nothing to do is left alone; --resume of a DB that does not exist makes none."""
    db = tmp_path / "c.sqlite"
    shutil.copy(campaign_db, db)
    before = db.read_bytes()
    text = CAMPAIGN.read_text()
    shutil.copy(CAMPAIGN.with_name("tiny.toml"), tmp_path / "tiny.toml")
    for (old, new), words in DISAGREE.items():
        assert old in text
        (tmp_path / "edited.toml").write_text(text.replace(old, new))
        one_line_error(cli("campaign", str(tmp_path / "edited.toml"), "--db", str(db),
                           "--resume", "-n", "1"), words, "edited.toml" if "holds" not in words
                       else "")
        assert db.read_bytes() == before
    one_line_error(cli("campaign", str(CAMPAIGN), "--db", str(db), "-n", "1"), "--resume")
    done = cli("campaign", str(CAMPAIGN), "--db", str(db), "--resume", "-n", "1")
    assert done.returncode == 0 and "all 3 runs already finished" in done.stdout
    assert db.read_bytes() == before
    one_line_error(cli("campaign", str(CAMPAIGN), "--db", str(tmp_path / "no.sqlite"),
                       "--resume"), "no such database to resume")
    assert not (tmp_path / "no.sqlite").exists()


def test_a_resumed_campaign_must_match_its_pre_registration(tmp_path: Path, cli: Any) -> None:
    """A campaign pre-registered in its DB (file hash and seeds) resumes with the same file;
    changed seeds, or any other change to the file (a comment), is refused in one line naming
    the pre-registration, the DB byte for byte as it was."""
    db = build_campaign_db(tmp_path / "c.sqlite", register=True)
    before = db.read_bytes()
    shutil.copy(CAMPAIGN.with_name("tiny.toml"), tmp_path / "tiny.toml")
    text = CAMPAIGN.read_text()
    same = tmp_path / "same.toml"
    same.write_text(text)
    done = cli("campaign", str(same), "--db", str(db), "--resume", "-n", "1")
    assert done.returncode == 0 and "all 3 runs already finished" in done.stdout, done.stderr
    edited = tmp_path / "edited.toml"
    edited.write_text(text.replace("seeds = [3]", "seeds = [3, 4]"))
    one_line_error(cli("campaign", str(edited), "--db", str(db), "--resume", "-n", "1"),
                   "pre-registered with seeds [3] (1), the file now gives [3, 4] (2)")
    edited.write_text(text + "# one more comment\n")
    one_line_error(cli("campaign", str(edited), "--db", str(db), "--resume", "-n", "1"),
                   "the campaign file changed since campaign 'tiny-peers' was pre-registered")
    assert db.read_bytes() == before


def test_a_campaign_stored_before_a_field_was_added_still_resumes(
        tmp_path: Path, cli: Any, campaign_db: Path) -> None:
    """A run stored by a version without a field added since (``task.k7``, whose default
    leaves the run as it was) is still the campaign's run: --resume finds it, not a
    disagreement; a field changed from its default still disagrees."""
    db = tmp_path / "c.sqlite"
    shutil.copy(campaign_db, db)
    shutil.copy(CAMPAIGN.with_name("tiny.toml"), tmp_path / "tiny.toml")
    edit(db, "UPDATE runs SET experiment = json_remove(experiment, '$.experiment.task.k7')")
    done = cli("campaign", str(CAMPAIGN), "--db", str(db), "--resume", "-n", "1")
    assert done.returncode == 0 and "all 3 runs already finished" in done.stdout, done.stderr
    edit(db, "UPDATE runs SET experiment = json_set(experiment, '$.experiment.task.k7', 1.0)")
    one_line_error(cli("campaign", str(CAMPAIGN), "--db", str(db), "--resume", "-n", "1"),
                   "differs from the run already in the DB")


def test_compare_says_what_it_cannot_compare(tmp_path: Path, cli: Any, campaign_db: Path) -> None:
    """ens3 compare: a missing DB, a DB without campaigns, an output path that is a file, a
    DB with two campaigns (without --campaign) → one line `compare: …`, exit 2, no output
    directory made; runs not finished are said, in the report and on stderr; a pair of arms
    with too few runs says why there is no test."""
    db = tmp_path / "c.sqlite"
    shutil.copy(campaign_db, db)
    out = tmp_path / "report"

    def compare(*args: str) -> Any:
        return cli("compare", *args, "-o", str(out), "--no-retest")

    missing = compare(str(tmp_path / "none.sqlite"))
    assert missing.returncode == 2 and missing.stderr.startswith("ens3: error: compare: ")
    empty = tmp_path / "empty.sqlite"
    with Store.open(empty):
        pass
    assert "holds no campaign runs" in compare(str(empty)).stderr
    (tmp_path / "file").write_text("")
    bad_out = cli("compare", str(db), "-o", str(tmp_path / "file"))
    assert bad_out.returncode == 2 and "is not a directory" in bad_out.stderr
    assert not out.exists()
    edit(db, "UPDATE runs SET experiment = json_set(experiment, '$.campaign.name', 'other') "
             "WHERE id = 3", "UPDATE runs SET status = 'interrupted' WHERE id = 2")
    two = compare(str(db))
    assert two.returncode == 2 and "holds campaigns 'other', 'tiny-peers'" in two.stderr
    assert "--campaign" in two.stderr and not out.exists()
    ok = compare(str(db), "--campaign", "tiny-peers")
    assert ok.returncode == 0, ok.stderr
    assert "1 of 2 runs not finished" in ok.stderr
    text = (out / "report.md").read_text()
    assert "**Not finished: 1 of 2 runs** (1 interrupted)" in text
    assert "No test (an arm has fewer than two runs)." in text and ". ." not in text


def test_a_campaign_run_is_resumed_by_its_campaign(tmp_path: Path, cli: Any,
                                                   campaign_db: Path) -> None:
    """`ens3 run --resume` (or `ens3 coordinator --resume`) of a campaign DB is refused in
    one line pointing at `ens3 campaign --resume`: one run alone would leave the others
    behind, and could race the campaign process driving it."""
    db = tmp_path / "c.sqlite"
    shutil.copy(campaign_db, db)
    edit(db, "UPDATE runs SET status = 'interrupted' WHERE id = 2")
    before = db.read_bytes()
    for command in (["run", "--resume", str(db), "--inline"], ["coordinator", "--resume", str(db)]):
        out = cli(*command)
        assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
        assert "run 2 belongs to campaign 'tiny-peers'" in out.stderr
        assert "ens3 campaign CAMPAIGN.toml --db" in out.stderr
    assert db.read_bytes() == before


def test_compare_checks_the_stored_retest_bounds(tmp_path: Path, cli: Any,
                                                 campaign_db: Path) -> None:
    """The held-out re-test read from a DB is bounded like the campaign file's: a DB edited to
    ask 10**9 episodes per world is one line, not an allocation of 10**9 genomes."""
    db = tmp_path / "c.sqlite"
    shutil.copy(campaign_db, db)
    edit(db, "UPDATE runs SET experiment = json_set(experiment, '$.campaign.held_out.episodes', "
             "1000000000)")
    out = cli("compare", str(db), "-o", str(tmp_path / "r"))
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert "campaign held_out: episodes: Input should be less than or equal to 1000" in out.stderr
    assert not (tmp_path / "r").exists()


def test_a_campaign_may_not_train_on_a_sealed_suite_it_is_judged_on(tmp_path: Path,
                                                                     cli: Any) -> None:
    """A sealed suite named in a campaign's ``suites`` (the report's test) seals its worlds
    as one listed in ``sealed`` would: an arm whose stage is one of them — the same geometry
    under another name — is refused in one line, and no DB is made."""
    shutil.copy(CAMPAIGN.with_name("tiny.toml"), tmp_path / "tiny.toml")
    simple = Path(__file__).resolve().parents[2] / "ens3/worker/sim/worlds/simple.toml"
    (tmp_path / "room.toml").write_text(simple.read_text().replace('name = "simple"',
                                                                  'name = "room"'))
    (tmp_path / "test.toml").write_text(
        'name = "test"\nsealed = true\nworlds = ["room.toml"]\nepisodes = 2\nsteps = 10\n'
        'seed = 1\nbar = 0.5\n[criterion]\nkind = "survive"\n')
    (tmp_path / "c.toml").write_text(f'name = "b"\nseeds = [1]\nsuites = ["test.toml"]\n{ARM}')
    one_line_error(cli("campaign", str(tmp_path / "c.toml"), "--db",
                       str(tmp_path / "c.sqlite"), "-n", "1"), "arm a", "sealed world")
    assert list(tmp_path.glob("c.sqlite*")) == []
    (tmp_path / "test.toml").write_text((tmp_path / "test.toml").read_text()
                                        .replace("sealed = true", "sealed = false"))
    out = cli("campaign", str(tmp_path / "c.toml"), "--db", str(tmp_path / "c.sqlite"),
              "--preregister")
    assert out.returncode == 0 and "pre-registered (sha256" in out.stdout, out.stderr
    with Store.open(tmp_path / "c.sqlite", readonly=True) as store:
        reg = store.registration("b")
        assert reg is not None and reg.seeds == [1] and store.runs() == []


def test_compare_reports_rates_with_intervals_and_the_pre_registration(
        tmp_path: Path, cli: Any) -> None:
    """ens3 compare on a pre-registered campaign with --suite FILE: the report states the
    pre-registration (hash, seeds, before the first run), each arm's champions passing the
    suite as k/n = % [Clopper–Pearson], the sealed suite's earlier uses (0, then the first
    report's 3 on a second report), and the threshold read off the fixed re-evaluation."""
    db = build_campaign_db(tmp_path / "c.sqlite", register=True)
    simple = Path(__file__).resolve().parents[2] / "ens3/worker/sim/worlds/simple.toml"
    suite = tmp_path / "s.toml"
    suite.write_text(f'name = "s"\nsealed = true\ntask = "obstacle"\nworlds = ["{simple}"]\n'
                     'episodes = 2\nsteps = 20\nseed = 9\nbar = 0.5\n[criterion]\n'
                     'kind = "survive"\n')
    out = tmp_path / "r"
    for seen in (0, 3):
        done = cli("compare", str(db), "-o", str(out), "--suite", str(suite), "--json")
        assert done.returncode == 0, done.stderr
        summary = json.loads(done.stdout)
        assert summary["suites"]["s"]["consulted_before"] == seen
        text = (out / "report.md").read_text()
        assert f"## Suite s (sealed; consulted {seen} times before this report)" in text
    sha = hashlib.sha256(CAMPAIGN.read_text().encode()).hexdigest()
    assert f"before its first run: campaign file sha256 `{sha}`, 1 seeds (3)." in text
    assert re.search(r"\| ens3 \| [01]/1 = (0|100) % \[(0|2|3), (98|97|100)\] \|", text), text
    assert "judged on each generation's best re-evaluated on the campaign's fixed" in text
    assert all(a["reevaluated"] == 1 for a in summary["arms"].values())


def test_an_interim_look_keeps_the_sealed_suites_sealed(tmp_path: Path, cli: Any) -> None:
    """compare --interim on a campaign not finished: only the seeds every arm finished count
    (none here but a second seed's complete runs), the campaign's sealed suite is not judged
    and no use of it is recorded; the report says so."""
    from ens3.common.suite import load_suite, suite_hash

    db = build_campaign_db(tmp_path / "c.sqlite", register=True)
    simple = Path(__file__).resolve().parents[2] / "ens3/worker/sim/worlds/simple.toml"
    suite = tmp_path / "s.toml"
    suite.write_text(f'name = "s"\nsealed = true\ntask = "obstacle"\nworlds = ["{simple}"]\n'
                     'episodes = 2\nsteps = 20\nseed = 9\nbar = 0.5\n[criterion]\n'
                     'kind = "survive"\n')
    ref = json.dumps([{"path": str(suite), "name": "s", "hash": suite_hash(load_suite(suite))}])
    edit(db, f"UPDATE runs SET experiment = json_set(experiment, '$.campaign.suites', "
             f"json('{ref}'))", "UPDATE runs SET status = 'interrupted' WHERE id = 2")
    refused = cli("compare", str(db), "-o", str(tmp_path / "r"), "--interim")
    assert refused.returncode == 2 and "no seed has finished in every arm" in refused.stderr
    edit(db, "UPDATE runs SET status = 'finished' WHERE id = 2",  # seed 3 complete, and a
         "INSERT INTO runs (name, experiment, seed, status, code_version, created_at, params) "
         "SELECT name, json_set(experiment, '$.campaign.seed', 4), 4, 'interrupted', "
         "code_version, created_at, params FROM runs WHERE id = 1")  # seed 4 begun
    done = cli("compare", str(db), "-o", str(tmp_path / "r"), "--interim", "--json")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["suites"] == {} and [r["run_id"] for r in summary["runs"]] == [1, 2, 3]
    assert "**Interim look**" in (tmp_path / "r" / "report.md").read_text()
    with Store.open(db, readonly=True) as store:
        assert store.suite_uses() == []
