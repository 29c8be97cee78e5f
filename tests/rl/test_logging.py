from datetime import timedelta

from deltaloco.rl.logging import Progress, progress_line


def test_progress_excludes_evaluated_and_checkpointed_iterations():
    p = Progress(total=10)
    p.add(1.0, plain=True)
    p.add(100.0, plain=False)
    p.add(3.0, plain=True)
    assert p.mean_iteration_s() == 2.0
    assert p.eta(3) == timedelta(seconds=12)
    row = {
        "iteration": 3,
        "steps_per_s": 1234.0,
        "time_collect_s": 0.5,
        "time_learn_s": 0.25,
        "reward_per_step": 0.01,
        "curriculum/stage/hills": 2.5,
        "evaluated": False,
    }
    line = progress_line(row, 10, p.eta(3), ["hills"])
    assert "it 3/10" in line and "1,234 steps/s" in line and "hills 2.50" in line and "ETA 0:00:12" in line


def test_the_eta_leaves_out_the_first_iteration_of_the_process():
    """The first iteration compiles kernels (1:27:04 was the first ETA of a 100-iteration CPU run)."""
    p = Progress(total=100, first=40)  # a resumed run's first iteration is 40
    p.add(600.0, plain=False, iteration=40)
    assert p.eta(40) is None and "ETA after the next iteration" in progress_line(
        {
            "iteration": 40,
            "steps_per_s": 1.0,
            "time_collect_s": 1.0,
            "time_learn_s": 1.0,
            "reward_per_step": 0.0,
        },
        100,
        p.eta(40),
        [],
    )
    p.add(2.0, plain=True, iteration=41)
    p.add(4.0, plain=True, iteration=42)
    assert p.mean_iteration_s() == 3.0 and p.eta(42) == timedelta(seconds=3 * 57)
