"""The one episode runner: autoreset, early stop, hooks, and the same steps as stepping by hand."""
import numpy as np

from skillswitch.tasks import SkillTask, goal_config, task_config
from skillswitch.tasks.goal import GoalTask
from skillswitch.tasks.runner import run


def test_run_is_stepping_by_hand_with_autoreset_and_hooks():
    by_hand, runner = (SkillTask(task_config("trot", episode_steps=3), num=2, seed=4) for _ in range(2))
    actions = np.random.default_rng(0).uniform(-0.3, 0.3, (7, 2, 12)).astype(np.float32)
    obs = by_hand.reset()
    expected = []
    for t in range(7):
        next_obs, reward, terminated, truncated, _ = by_hand.step(actions[t])
        expected.append((obs, reward, terminated | truncated))
        done = terminated | truncated
        obs = by_hand.reset(np.flatnonzero(done)) if done.any() else next_obs
    seen = []
    run(runner, lambda o, t: actions[t], 7, obs=runner.reset(), autoreset=True,
        on_step=lambda s: seen.append((s.obs, s.reward, s.done)))
    assert [d.all() for _, _, d in seen] == [False, False, True, False, False, True, False]
    for (o, r, d), (eo, er, ed) in zip(seen, expected):
        np.testing.assert_array_equal(o, eo)
        np.testing.assert_array_equal(r, er)
        np.testing.assert_array_equal(d, ed)


def test_stop_when_done_and_before_step_see_what_the_policy_sees():
    task = SkillTask(task_config("trot", episode_steps=4), num=1, seed=0)
    task.reset()
    steps = []
    run(task, lambda o, t: np.zeros((1, 12)), 100, on_step=steps.append, stop_when_done=True)
    assert len(steps) == 4 and steps[-1].truncated.all()
    goal = GoalTask(goal_config(), num=2, seed=0)
    goal.reset()
    seen = []

    def move_goals(task, t):
        task.set_goal([0, 1], task.sim.state.base_pos[:, :2] + [[3.0, 0.0], [0.0, 3.0]])

    run(goal, lambda o, t: seen.append(o.copy()) or np.zeros((2, 12)), 2, before_step=move_goals)
    np.testing.assert_allclose(np.hypot(*seen[0][:, 21:23].T) * 15.0, 3.0, rtol=1e-5)   # the moved goal


def test_a_rollout_runs_on_one_blas_thread_even_in_a_process_that_did_not_ask_for_it():
    """A library call without the entry point's settings (numpy's BLAS on every core) steps the
    policy on one BLAS thread, as the CLI does, and gives the process its threads back after."""
    import os
    import subprocess
    import sys

    code = ("import numpy as np; from threadpoolctl import threadpool_info as info; "
            "from skillswitch.tasks import SkillTask, task_config; from skillswitch.tasks.runner import run; "
            "blas = lambda: max(p['num_threads'] for p in info() if p['user_api'] == 'blas'); "
            "task = SkillTask(task_config('trot'), num=1, seed=0); seen = []; "
            "run(task, lambda o, t: seen.append(blas()) or np.zeros((1, 12), np.float32), 2); "
            "print(blas(), seen)")
    environment = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    environment["OPENBLAS_NUM_THREADS"] = "2"
    out = subprocess.run([sys.executable, "-c", code], env=environment, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split(maxsplit=1) == ["2", "[1, 1]\n"]
