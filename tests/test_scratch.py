"""The scratch physics (sim/scratch.py): quiet rows stepped in one call of MuJoCo's batch compute what each
simulator computes on its own data, and a row that diverges there is reported alone."""

import mujoco
import numpy as np

from bipedbc.sim.pushes import parse_push
from bipedbc.sim.scratch import SPEC, ScratchPhysics
from bipedbc.sim.simulator import Simulator, saturate_batch

TAU = np.array([[0.4, -1.0, 2.0, -0.4, 1.0, 2.0]])


def _sims():
    """Four standing robots; the third is pushed from its fifth tick on (it steps alone then)."""
    pushes = [[], [], [parse_push("square:amp=20,width=0.05,start=0.008")], []]
    return [Simulator(p, 0.2) for p in pushes]


def test_quiet_rows_stepped_together_equal_their_own_data_and_a_diverging_row_is_reported_alone():
    alone, shared = _sims(), _sims()
    for sim in alone + shared:  # the same first tick on their own data, so the rows differ in their start
        sim.advance(saturate_batch(TAU, sim.data.qvel[None, sim.robot.joint_dofs])[0].tolist())
    scratch = ScratchPhysics(shared)
    n = len(shared)
    balance = np.empty((n, shared[0].robot.balance_sensors.stop - shared[0].robot.balance_sensors.start))
    pushed = []
    for k in range(10):
        tau = np.repeat(TAU * (1.0 + 0.1 * k), n, axis=0)
        if k == 6:  # row 1 blows up during a quiet tick
            scratch.set_state(1, scratch._qvel, 1e12)
            alone[1].data.qvel[:] = 1e12
        unstable = scratch.step(range(n), tau, balance, False, None, pushed.append)
        for i, sim in enumerate(alone):
            if sim.unstable is None:
                sim.advance(tau[i].tolist())
        assert unstable == ([1] if k == 6 else []), (k, unstable)
        if k == 6:
            break
        for i, sim in enumerate(alone):
            own = np.empty(scratch.state.shape[1])
            mujoco.mj_getState(sim.model, sim.data, own, SPEC)
            assert np.array_equal(scratch.state[i], own), (k, i)
            assert np.array_equal(balance[i], sim.data.sensordata[sim.robot.balance_sensors]), (k, i)
            assert shared[i].tick == sim.tick and shared[i].pushes_next_tick() == sim.pushes_next_tick()
    assert pushed and set(pushed) == {2}
    assert "unstable" in shared[1].unstable and shared[1].unstable_time == alone[1].unstable_time
    assert [s.unstable is None for s in shared] == [True, False, True, True]
