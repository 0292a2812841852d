"""Online monitoring: the measured arm, checked against the phase's collision world,
stops before it reaches what the plan did not know about (simulated time: exact)."""

import numpy as np
import pytest

from bob_opt.collision import geometry
from bob_opt.collision.world import CollisionWorld, Obstacle
from bob_opt.control import execute
from bob_opt.control.monitor import ClearanceMonitor
from bob_opt.emulator.process import EmulatorProcess
from bob_opt.errors import CollisionRisk
from bob_opt.hardware.bus import BusConfig, DynamixelBus
from bob_opt.kinematics.forward import forward_kinematics
from bob_opt.scene.library import pose

from test_bus import reference_move
from bob_opt.model.arm_model import default_model

MODEL = default_model()


@pytest.fixture
def arm():
    with EmulatorProcess() as emu:
        bus = DynamixelBus(BusConfig(emu.port, latency=0.003), MODEL, clock=emu.clock).open()
        yield emu, bus
        bus.close()


@pytest.mark.parametrize("margin", [0.001, 0.005])
def test_an_obstacle_the_plan_did_not_know_stops_the_arm_before_contact(arm, margin):
    """The stop is commanded before the measured clearance reaches 0; with a margin that
    covers the arm's braking (5 mm at this speed) it comes to rest clear of the box."""
    emu, bus = arm
    traj = reference_move(bus.read_state().q, 0.3)
    empty = CollisionWorld(MODEL, tool="standard", obstacles=[Obstacle("table", geometry.table())])
    # a 3 cm cube right where the tip passes half-way through the motion
    tip = forward_kinematics(traj.position(traj.duration / 2), "standard")[:3, 3]
    box = Obstacle("box", geometry.cube(0.03), pose(*tip))
    world = CollisionWorld(MODEL, tool="standard", obstacles=[Obstacle("table", geometry.table()), box])
    planned = min(empty.clearance(q).distance for q in traj.sample(dt=0.01).position)
    assert world.clearance(traj.position(0.0)).distance > 0.01  # clear at the start
    monitor = ClearanceMonitor(world, traj, planned, margin=margin)
    with pytest.raises(CollisionRisk) as exc:
        execute(bus, traj, monitor=monitor)
    assert "box" in exc.value.pair
    assert 0.0 < exc.value.distance < margin  # stop commanded before contact
    assert monitor.min_clearance > 0.0
    assert exc.value.record.t[-1] < traj.duration / 2
    # commanded to rest at once
    last = emu.command("sync_writes")[-1]
    assert all(v == 0 for v in last[3].values())
    assert monitor.queries < monitor.cycles  # not one FCL query per cycle
    bus.clock.sleep(0.3)
    at_rest = world.clearance(bus.read_state().q).distance
    if margin >= 0.005:
        assert at_rest > 0.001  # braked clear of it


def test_a_tip_far_from_its_plan_stops_the_arm(arm):
    _, bus = arm
    q0 = bus.read_state().q
    traj = reference_move(q0, 0.3)
    other = reference_move(q0, 0.5)  # the plan the monitor knows goes elsewhere
    world = CollisionWorld(MODEL, tool="standard", obstacles=[Obstacle("table", geometry.table())])
    monitor = ClearanceMonitor(world, other, planned_clearance=0.004)
    assert monitor.tip_limit == pytest.approx(0.003)  # planned clearance - margin
    with pytest.raises(CollisionRisk) as exc:
        execute(bus, traj, monitor=monitor)
    assert exc.value.pair is None and exc.value.distance > monitor.tip_limit
    assert "from its planned path" in str(exc.value)


def test_the_monitor_queries_often_enough_never_to_skip_a_clearance():
    """Between two clearance queries no robot point moves further than the clearance the
    first one found, less the margin: the swept check's own bound, on the measured path."""
    from bob_opt.collision.swept import motion_radii

    world = CollisionWorld(MODEL, tool="standard", obstacles=[Obstacle("table", geometry.table())])
    traj = reference_move(np.array([0.0, -1.05, 0.35, 0.70]), 1.0)
    monitor = ClearanceMonitor(world, traj, margin=0.001, every=1000)
    t = np.arange(0.0, traj.duration, 0.0015)
    path = traj.position(t)
    queries = []  # (cycle, the clearance found: exact, or the cutoff the covers cleared)
    for k, (tk, q) in enumerate(zip(t, path)):
        before = monitor.queries
        monitor(tk, q)
        if monitor.queries > before:
            queries.append((k, monitor._room + monitor.margin))
    assert 3 < len(queries) < len(t) / 2
    step = np.abs(np.diff(path, axis=0)) @ motion_radii(world)  # bound per sample
    for (ka, found), (kb, _) in zip(queries, queries[1:]):
        assert kb == ka + 1 or step[ka:kb].sum() <= found - monitor.margin


def test_the_covers_answer_far_queries_as_fcl_does():
    """A query the sphere covers clear by the cutoff gets the exact query's own answer
    (the cutoff): on a measured path that passes a box, a monitor with the covers and one
    asking FCL every time find the same clearances at the same cycles, and the same
    least clearance; the covers answer most of them."""
    traj = reference_move(np.array([0.0, -1.05, 0.35, 0.70]), 1.0)
    tip = forward_kinematics(traj.position(traj.duration / 2), "standard")[:3, 3]
    obstacles = [Obstacle("table", geometry.table()),
                 Obstacle("box", geometry.cube(0.03), pose(tip[0], tip[1], tip[2] - 0.045))]
    rng = np.random.default_rng(8)
    t = np.arange(0.0, traj.duration, 0.0015)
    path = traj.position(t) + rng.normal(size=(len(t), 4)) * 2e-3  # tracking error
    seen = []
    for covers in (True, False):
        world = CollisionWorld(MODEL, tool="standard", obstacles=obstacles)
        monitor = ClearanceMonitor(world, traj, margin=0.001)
        exact = [0]
        if not covers:
            monitor._covers = None
        real = world.clearance

        def counted(q, cutoff=np.inf):
            exact[0] += 1
            return real(q, cutoff)

        world.clearance = counted
        rooms = []
        for tk, q in zip(t, path):
            monitor(tk, q)
            rooms.append((monitor.queries, monitor._room))
        seen.append((rooms, monitor.min_clearance, exact[0], monitor.queries))
    (rooms, least, fcl, queries), (rooms_fcl, least_fcl, fcl_all, queries_fcl) = seen
    assert rooms == rooms_fcl and least == least_fcl and queries == queries_fcl
    assert least < 0.01  # the path does pass the box
    assert fcl_all == queries and fcl < queries / 3


def test_the_path_window_is_the_polyline_distance_bit_for_bit():
    """The monitor precomputes the planned path's segments once and takes a window of
    them each cycle: the same distance, to the bit, as the window's own polyline."""
    from bob_opt._geometry import distance_to_polyline, distance_to_segments, polyline_segments

    rng = np.random.default_rng(4)
    line = np.cumsum(rng.normal(size=(900, 3)) * 1e-3, axis=0)
    segments = polyline_segments(line)
    for _ in range(200):
        lo = int(rng.integers(0, 897))
        hi = int(rng.integers(lo + 2, 901))
        tip = line[int(rng.integers(0, 900))] + rng.normal(size=3) * 1e-3
        window = [s[lo:hi - 1] for s in segments]
        assert distance_to_segments(tip[None], *window)[0] == distance_to_polyline(tip, line[lo:hi])[0]


@pytest.mark.parametrize("tool", ["standard", "pen"])
def test_the_compiled_tip_check_is_the_forward_kinematics_and_polyline_distance(tool):
    """Each cycle the monitor's tip and its distance to the planned path come from one
    compiled call: the same distance as the numpy forward kinematics and the window's
    polyline give, to rounding, at every time (the path's ends and a held tip too)."""
    from bob_opt._geometry import distance_to_polyline
    from bob_opt.control.monitor import WINDOW, tip_deviation

    world = CollisionWorld(MODEL, tool=tool, obstacles=[Obstacle("table", geometry.table())])
    traj = reference_move(np.array([0.0, -1.0, 0.3, 0.7]), 0.4)
    monitor = ClearanceMonitor(world, traj)
    rng = np.random.default_rng(3)
    tip_of = monitor._tip
    for t in np.concatenate([[0.0, 1e-4, traj.duration], rng.uniform(0.0, traj.duration, 200)]):
        q = traj.position(t) + rng.normal(size=4) * 0.01
        tip = tip_of(q)[0, :3, 3]
        lo, hi = monitor._window(t)
        expected = distance_to_polyline(tip, monitor._planned[lo:hi])[0]
        assert monitor.path_deviation(t, tip) == expected
        compiled = tip_deviation(q, *monitor._placed, *monitor._segments, lo, hi - 1)
        assert compiled == pytest.approx(expected, abs=1e-12)
        assert expected > 0.0 and lo <= t / 1e-3 < hi and hi - lo > WINDOW / 1e-3
    late = traj.duration + 1.0  # past the window's end: the distance to the path's end
    assert monitor._window(late)[1] - monitor._window(late)[0] < 2
    tip = tip_of(traj.position(late))[0, :3, 3] + 0.001
    assert monitor.path_deviation(late, tip) == pytest.approx(np.sqrt(3) * 0.001)
    before = monitor.max_tip_deviation
    monitor(0.5, traj.position(0.5) + 0.002)  # 2 mrad off on every joint: some mm
    assert monitor.max_tip_deviation > before


_LOOP_COMPILES = """
import sys
from numba.core import event
import bob_opt.control as control
import bob_opt.control.executor as executor
from bob_opt.tasks.task import load_task

inside, seen = [False], []

class Listener(event.Listener):
    def on_start(self, ev):
        if inside[0]:
            seen.append(ev.data["dispatcher"].py_func.__qualname__)
    def on_end(self, ev):
        pass

event.register("numba:compile", Listener())
run_one = executor.execute

def watched(*args, **kwargs):
    inside[0] = True
    try:
        return run_one(*args, **kwargs)
    finally:
        inside[0] = False

executor.execute = control.execute = watched
task = load_task(sys.argv[1])
run = task.plan().time(task.timing).verify().execute(progress=False)
print(run.outcome, ",".join(sorted(set(seen))) or "-")
"""


@pytest.mark.slow
def test_nothing_is_compiled_inside_the_control_loop_on_a_cold_machine(tmp_path):
    """On a machine whose numba cache is empty, every kernel the loop calls (the
    monitor's tip and cover checks) is compiled before the bus opens: a compile in the
    loop is a stall of a second, which a real arm's Bus Watchdog would trip on."""
    import os
    import subprocess
    import sys

    from bob_opt.bench.record_bench import TASK

    task = tmp_path / "tiny.toml"
    task.write_text(TASK)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    done = subprocess.run([sys.executable, "-c", _LOOP_COMPILES, str(task)], env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split()[-2:] == ["ok", "-"], done.stdout
