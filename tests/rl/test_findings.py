"""The paper's findings as tests on Tables III-V: the paper's own numbers pass them all, and each test fails
when the table it reads says otherwise."""

import copy

from agcp_mj.rl import paper
from agcp_mj.rl.findings import paper_findings


def _tables():
    return copy.deepcopy(paper.TABLE_III), dict(paper.TABLE_IV), copy.deepcopy(paper.TABLE_V)


def test_every_finding_holds_on_the_papers_own_tables():
    findings = paper_findings(*_tables())
    assert len(findings) == 8
    assert [f.verdict for f in findings] == ["holds"] * 8, [(f.claim, f.numbers) for f in findings]


def test_each_finding_fails_where_its_table_contradicts_it():
    checks = []
    t3, t4, t5 = _tables()
    t3[0.78]["hsac"] = (0.40, 50.0, 0.50)  # an off-policy learner with a smaller distance than HPPO-AT's 0.5249
    checks.append((0, (t3, t4, t5)))
    t3, t4, t5 = _tables()
    t3[0.98]["hddpg"] = (0.29, 20.0, 0.51)  # faster than No-Coop's 22.10 ms
    checks.append((1, (t3, t4, t5)))
    t3, t4, t5 = _tables()
    t3[0.78]["all-random"] = (0.37, 120.0, 0.59)  # slower than Full-Coop's 112.47 ms
    checks.append((2, (t3, t4, t5)))
    t3, t4, t5 = _tables()
    t4["mask ratio 0"] = (0.35, 235.32, None)  # sending everything loses AP (a latency that costs AP)
    checks.append((3, (t3, t4, t5)))
    t3, t4, t5 = _tables()
    t4["weights 1:5"] = (0.30, 30.0, None)  # still cooperating at 1:5: 30 ms against No-Coop's 22.10
    checks.append((4, (t3, t4, t5)))
    t3, t4, t5 = _tables()
    t4["partners cav"] = (0.50, 41.0, None)  # CAVs alone the most accurate
    checks.append((5, (t3, t4, t5)))
    t3, t4, t5 = _tables()
    t5[0.98]["hppo"] = (0.25, 33.32, 0.4866)  # the MLP policy loses more AP than NoFusionAT
    checks.append((6, (t3, t4, t5)))
    t3, t4, t5 = _tables()
    for m in ("hsac", "hddpg", "htd3"):  # each behind HPPO-AT's 0.4821, their mean below the PPO family's 0.4861
        t3[0.98][m] = (*t3[0.98][m][:2], 0.484)
    checks.append((7, (t3, t4, t5)))
    for index, tables in checks:
        verdicts = [f.verdict for f in paper_findings(*tables)]
        assert verdicts[index] == "does not hold", (index, verdicts)
        assert verdicts.count("holds") == 7, (index, verdicts)


def test_findings_whose_rows_were_not_run_say_so():
    t3 = {0.78: {"hppo-at": (0.5, 10.0, 0.2), "no-coop": (0.45, 0.5, 0.3), "full-coop": (0.5, 50.0, 0.4)}}
    findings = paper_findings(t3, {}, {})
    assert [f.verdict for f in findings] == ["holds", "holds", "not run", "not run", "not run", "not run",
                                             "not run", "not run"]  # fmt: skip
    assert "max-fusion" in findings[6].numbers  # Table V needs NoFusionAT's traces
