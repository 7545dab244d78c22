"""The job chain of a best-of-N plan, and how its candidates are ranked."""

from shared.queue import plan_chain
from shared.scoring import WEIGHTS, choose, score_candidate


def test_candidates_wait_for_their_stage_and_the_next_stage_for_the_choice() -> None:
    jobs = plan_chain(2, "franka_panda", samples=2)
    assert [(job.name, job.depends_on) for job in jobs] == [
        ("planner-1", None),
        ("extractor-1-1", ["planner-1"]),
        ("executor-1-1", ["extractor-1-1"]),
        ("extractor-1-2", ["planner-1"]),
        ("executor-1-2", ["extractor-1-2"]),
        ("select-1", ["executor-1-1", "executor-1-2"]),
        ("planner-2", None),
        ("extractor-2-1", ["planner-2"]),
        ("executor-2-1", ["extractor-2-1"]),
        ("extractor-2-2", ["planner-2"]),
        ("executor-2-2", ["extractor-2-2"]),
        ("select-2", ["executor-2-1", "executor-2-2"]),
        ("extractor", None),
        ("executor", None),
        ("replay", None),
    ]
    assert {job.queue for job in jobs if job.name.startswith(("extractor-", "select-"))} == {"extractor"}
    assert [job.candidate for job in jobs if job.name.startswith("extractor-1-")] == [1, 2]


def test_one_sample_keeps_the_plain_chain_and_no_robot_skips_candidate_execution() -> None:
    assert [job.name for job in plan_chain(2, "none")] == ["planner-1", "planner-2", "extractor"]
    jobs = plan_chain(1, "none", samples=3)
    assert [job.name for job in jobs] == [
        "planner-1",
        "extractor-1-1",
        "extractor-1-2",
        "extractor-1-3",
        "select-1",
        "extractor",
    ]
    assert jobs[4].depends_on == ["extractor-1-1", "extractor-1-2", "extractor-1-3"]


def test_a_failed_extraction_scores_zero_and_ties_go_to_the_lowest_index() -> None:
    failed = [score_candidate(1, i, 10 + i, None, None, "no right hand was found") for i in (1, 2, 3)]
    assert [s.score for s in failed] == [0.0, 0.0, 0.0] and failed[0].weights == WEIGHTS
    assert failed[0].measured_fraction is None and failed[0].problem == "no right hand was found"
    ranked = choose(failed)
    assert [s.chosen for s in ranked] == [True, False, False]
    better = failed[2].model_copy(update={"score": 0.4})
    assert [s.chosen for s in choose([failed[0], failed[1], better])] == [False, False, True]
