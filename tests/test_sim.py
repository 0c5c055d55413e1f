import numpy as np
import pybullet
import pytest

from ewip_bullet import EWIPParams, EWIPSim


def test_reset_and_state_round_trip_in_the_papers_order():
    s = np.array([0.3, 0.1, 0.2, 3.0, 0.4, 0.5, 0.0, -0.7, 5.0, 0.1])
    with EWIPSim() as sim:
        assert np.allclose(sim.reset(s), s)
        assert np.allclose(sim.state(), s)
        assert sim.time == 0.0


def test_conventions_bob_leans_to_plus_x_and_wheel_rolls_to_plus_x():
    with EWIPSim() as sim:
        s = sim.rest_state()
        s[2] = 0.3
        sim.reset(s)
        bob = pybullet.getLinkState(sim.robot_id, sim.link_ids["bob"], physicsClientId=sim.client_id)[0]
        assert bob[0] == pytest.approx(0.375 * np.sin(0.3))
        assert bob[2] == pytest.approx(0.1 + 0.375 * np.cos(0.3))
        # Positive torque spins the wheel forward and the robot rolls toward +x without slipping.
        sim.reset(sim.rest_state())
        sim.step(0.05, 0.125 * 9.81, n_substeps=100)
        x, phi = sim.state()[0], sim.state()[3]
        assert x > 0 and phi > 0
        assert x == pytest.approx(0.1 * phi, abs=1e-6)


def test_stands_on_the_ground_and_holds_at_rest():
    p = EWIPParams()
    with EWIPSim(p) as sim:
        sim.step(0.0, p.bob_mass * p.gravity, n_substeps=500)
        s = sim.state()
        assert s[1] == pytest.approx(p.wheel_radius, abs=1e-4)  # z is the wheel centre height
        assert np.abs(s[[0, 2]]).max() < 1e-9 and abs(s[4] - p.link_length_nominal) < 1e-4
        assert sim.time == pytest.approx(0.5)


def test_inputs_beyond_the_limits_are_clipped():
    p = EWIPParams()
    with EWIPSim(p) as sim, EWIPSim(p) as ref:
        sim.step(10 * p.tau_max, -10 * p.f_in_max, n_substeps=20)
        ref.step(p.tau_max, -p.f_in_max, n_substeps=20)
        assert np.array_equal(sim.state(), ref.state())
    assert EWIPSim(p).clip_action(1e9, -1e9) == (p.tau_max, -p.f_in_max)


@pytest.mark.parametrize("tau, f_in", [(np.nan, 0.0), (0.0, np.inf), (-np.inf, 1.0)])
def test_non_finite_inputs_raise(tau, f_in):
    with EWIPSim() as sim, pytest.raises(ValueError, match="finite"):
        sim.step(tau, f_in)


@pytest.mark.parametrize(
    "index, value, match",
    [(4, 0.6, "l=0.6"), (4, 0.2, "l=0.2"), (2, 2.0, "theta=2.0"), (0, np.nan, "finite")],
)
def test_reset_outside_joint_limits_raises(index, value, match):
    with EWIPSim() as sim:
        s = sim.rest_state()
        s[index] = value
        with pytest.raises(ValueError, match=match):
            sim.reset(s)
        with pytest.raises(ValueError, match="shape"):
            sim.reset(np.zeros(9))


def test_bad_constructor_arguments_raise():
    with pytest.raises(ValueError, match="physics_dt"):
        EWIPSim(physics_dt=0.0)
    with pytest.raises(TypeError, match="EWIPParams"):
        EWIPSim(params={"wheel_mass": 1.0})


def test_each_simulation_has_its_own_client_and_close_releases_it():
    a, b = EWIPSim(), EWIPSim()
    assert a.client_id != b.client_id
    a.step(0.1, 0.0, n_substeps=50)
    assert b.state()[0] == 0.0  # stepping one world leaves the other alone
    cid = a.client_id
    a.close()
    a.close()  # idempotent
    assert not pybullet.isConnected(physicsClientId=cid)
    with pytest.raises(RuntimeError, match="closed"):
        a.state()
    b.close()


_LEAK_CHECK = """
import gc
from ewip_bullet import EWIPSim

def rss_mb():
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) / 1024 for line in f if line.startswith("VmRSS"))

for _ in range(20):  # warm up allocator pools
    EWIPSim().close()
gc.collect()
before = rss_mb()
for _ in range(250):
    with EWIPSim() as sim:
        sim.step(0.0, 1.0)
gc.collect()
print(rss_mb() - before)
"""


def test_creating_and_closing_250_simulations_does_not_leak():
    # In a fresh interpreter: in a test worker, other libraries' threads (JAX's, onnxruntime's) grow the
    # process by several MB on their own (11 MB seen), where 1,000 simulations alone grow it by 0.2 MB.
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _LEAK_CHECK], capture_output=True, text=True, timeout=200, check=True)
    growth = float(out.stdout.strip().splitlines()[-1])
    assert growth < 2.5, f"memory grew by {growth:.1f} MB over 250 simulations"   # 10 KB a simulation
