"""One-way coupling: a live 3D flow run drives the bundles (smcsim.coupling.one_way,
smcsim.simulation.coupled)."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from smcsim.bundles.flows import GridVelocitySequence
from smcsim.io.fields import read_grid_series
from smcsim.io.schema import load_case
from smcsim.simulation.bundles import run_bundle_case
from smcsim.simulation.coupled import FlowBundlesRunError, run_flow_with_bundles
from smcsim.simulation.flow import run_flow_case
from tests.test_bundles_run import read_vtp

INITIAL_GAP, SPEED = 0.005, 1.667e-3  # linear_compression_3d: h(t) = h0 - s t
THICK = np.pi / 4 * 0.5e-3**2  # m^2: a round bundle 0.5 mm thick
THICK_LINES = [
    {"center": [0.03, 0.025, 0.0025], "angle": 0.0, "length": 0.005, "elements": 4,
     "area": THICK},
    {"center": [0.02, 0.025, 0.0035], "angle": 45.0, "length": 0.005, "elements": 4,
     "area": THICK},
    {"center": [0.015, 0.02, 0.0015], "direction": [1.0, 1.0, 0.4], "length": 0.006,
     "elements": 6, "area": THICK},
]  # fmt: skip
WALL_LINES = [
    {"center": [0.02, 0.025, 0.00475], "angle": 90.0, "length": 0.005, "elements": 4,
     "area": THICK},
    {"center": [0.035, 0.025, 0.00025], "angle": 90.0, "length": 0.005, "elements": 4,
     "area": THICK},
]  # fmt: skip
"""Bundles across the channel touching the upper and the lower mold: the walls hold them."""
FRAME = 0.02
"""s: the flow step of the stored-series comparison, and its output interval (every step
writes its fields: the stable step stays above it until the end time 0.5 s)."""


def _last_nodes(out):
    return read_vtp(sorted((out / "bundles").glob("*.vtp"))[-1]).points


def _history(path):
    with open(path, newline="") as file:
        return list(csv.DictReader(file))


@pytest.fixture(scope="module")
def every_step_flow(tmp_path_factory):
    """linear_compression_3d to 0.5 s with its fields written at every step (0.02 s)."""
    case = load_case(
        "linear_compression_3d",
        {"run.final_gap": None, "run.end_time": 0.5, "output.interval": FRAME},
    )
    out = tmp_path_factory.mktemp("every_step_flow")
    result = run_flow_case(case, out)
    assert np.allclose(np.diff(result.column("time_s")), FRAME, rtol=1e-9, atol=0.0)
    assert (out / "fields.pvd").read_text().count("<DataSet") == len(result.rows)
    return case, out, result


def _series_case(flow_out, lines, end_time: float, max_step: float):
    """The bundle case of ``lines`` driven by the stored series of ``flow_out``."""
    return load_case(
        "bundle_shear",
        {"flow": {"kind": "grid", "path": str(flow_out / "fields.pvd"),
                  "flow_case": "linear_compression_3d"},
         "line": lines, "run.courant": 1.0, "run.max_step": max_step,
         "run.end_time": end_time, "output.interval": FRAME},
    )  # fmt: skip


def test_bundles_follow_the_plug_flow_of_a_live_linear_compression_3d_run(tmp_path):
    """linear_compression_3d to a 4 mm gap (frictionless plates: plug flow,
    ``x(t) = x0 h0 / h(t)``, ``z(t) = z0 h / h0``) with bundles driven by the live flow
    inside the case's mold, the bounds of the stored-series test in test_bundles_run.py:
    a bundle at x0 = 30 mm ends at x0 h0 / h within 1 % (measured -0.16 %), nodes stay
    between the plates, and a bundle at 45 degrees turns affinely to atan(h / h0)
    (measured 38.706 against 38.660 degrees) while sinking to z0 h / h0 within 1 %
    (measured +0.13 %). The fluid does not feel the bundles."""
    flow_case = load_case("linear_compression_3d", {"run.final_gap": 0.004, "output.interval": 0.1})
    bundle_case = load_case(
        "bundle_shear",
        {"line": [{"center": [0.03, 0.025, 0.0025], "angle": 0.0, "length": 0.005,
                   "elements": 4, "area": 3.1416e-8},
                  {"center": [0.02, 0.025, 0.004], "angle": 45.0, "length": 0.005,
                   "elements": 4, "area": 3.1416e-8}],
         "run.max_step": 0.005},
    )  # fmt: skip
    result = run_flow_with_bundles(flow_case, bundle_case, tmp_path)
    gap = result.column("gap_m")[-1]
    assert gap == pytest.approx(0.004, rel=1e-9)
    assert result.column("bundle_steps")[-1] > len(result.rows)  # sub-steps were taken
    nodes = _last_nodes(tmp_path)
    stretch = INITIAL_GAP / gap
    assert nodes[:5, 0].mean() == pytest.approx(0.03 * stretch, rel=0.01)
    half = 0.5 * 0.2e-3
    assert nodes[:, 2].min() >= half - 1e-12 and nodes[:, 2].max() <= gap - half + 1e-12
    second = nodes[5:]
    e = second[-1] - second[0]
    affine = np.degrees(np.arctan(1.0 / stretch))
    assert np.degrees(np.arctan2(e[1], e[0])) == pytest.approx(affine, abs=0.5)
    assert second[:, 2].mean() == pytest.approx(0.004 / stretch, rel=0.01)
    assert (tmp_path / "fields.pvd").is_file() and (tmp_path / "bundles.pvd").is_file()
    assert result.summary["bundles"]["bundle_count"] == 2


def test_live_coupling_equals_the_stored_series_coupling(every_step_flow, tmp_path):
    """The same flow live and read back from its fields.pvd (written at every step): with
    one bundle step per flow step (0.5 mm bundles, courant 1, max_step = the flow step),
    each bundle step samples the frame of its start time in both, the series without
    interpolation, and the walls are the mold at the stroke of the flow's history, so the
    nodes (two bundles held by the upper and the lower mold among them) agree to
    round-off after 25 steps (measured 1.4e-14 m;
    bound 1e-12 m: the VTU and CSV round trips are exact, and 1e-16 differences in the
    time arithmetic pass through the stiff truss solve, E A dt / (eta l^2) ~ 1e4).
    The fluid does not feel the bundles: every flow column equals the flow run's bit for
    bit."""
    flow_case, flow_out, flow = every_step_flow
    lines = THICK_LINES + WALL_LINES
    bundles = load_case("bundle_shear", {"line": lines, "run.courant": 1.0, "run.max_step": FRAME})
    live = run_flow_with_bundles(flow_case, bundles, tmp_path / "live")
    for name in flow.columns:
        assert np.array_equal(live.column(name), flow.column(name)), name
    assert np.all(np.diff(live.column("bundle_steps")) == 1)
    series = run_bundle_case(
        _series_case(flow_out, lines, float(flow.column("time_s")[-1]), FRAME),
        tmp_path / "series",
    )
    assert series.column("steps")[-1] == live.column("bundle_steps")[-1] == 25
    nodes = _last_nodes(tmp_path / "live")
    half = 0.25e-3
    np.testing.assert_allclose(nodes[-10:-5, 2], flow.column("gap_m")[-1] - half, rtol=1e-12)
    np.testing.assert_allclose(nodes[-5:, 2], half, rtol=1e-12)  # held by the walls
    difference = np.abs(nodes - _last_nodes(tmp_path / "series"))
    assert difference.max() < 1e-12
    moved = np.abs(_last_nodes(tmp_path / "live") - read_vtp(
        tmp_path / "live" / "bundles" / "bundles_00000.vtp").points).max()  # fmt: skip
    assert moved > 5e-3


def test_live_sub_steps_differ_from_the_series_by_its_frame_interpolation(
    every_step_flow, tmp_path
):
    """With n = 4 bundle sub-steps per flow step (max_step 5 ms), sub-step j of step k
    samples the frame of t_k live and ``v_k + (j / n) (v_{k+1} - v_k)`` from the series.
    To first order the straight bundle's centre then differs by
    ``delta = sum_k (n - 1) / (2 n) dt_k (v_{k+1} - v_k)(x_k) G_k``, carried to the end by
    the plug flow's stretch ``G_k = h_k / h_T`` along x and ``h_T / h_k`` along z, with
    the frames sampled at the live positions of every step: measured 2.2491e-05 m against
    2.2530e-05 m along x (0.17 %), -1.0463e-06 against -1.0423e-06 m along z (0.4 %);
    bound 2 % (the remainder is of second order in dt)."""
    flow_case, flow_out, flow = every_step_flow
    bundles = load_case(
        "bundle_shear", {"line": THICK_LINES, "run.courant": 1.0, "run.max_step": 0.005}
    )
    live = run_flow_with_bundles(flow_case, bundles, tmp_path / "live")
    assert np.all(np.diff(live.column("bundle_steps")) == 4)
    run_bundle_case(
        _series_case(flow_out, THICK_LINES, float(flow.column("time_s")[-1]), 0.005),
        tmp_path / "series",
    )
    stored = read_grid_series(flow_out / "fields.pvd")
    frames = GridVelocitySequence(
        origin=stored.origin, spacing=stored.spacing, times=stored.times,
        velocity=stored.fields["velocity_m_s"],
        active=stored.present & (stored.fields["fluid"] > 0.5), viscosity=1e5,
    )  # fmt: skip
    times, gaps = stored.times, flow.column("gap_m")
    paths = sorted((tmp_path / "live" / "bundles").glob("*.vtp"))
    assert len(paths) == len(times)
    weights = np.array([0.5, 1.0, 1.0, 1.0, 0.5]) / 4.0  # lumped drag of the end nodes
    n, predicted = 4, np.zeros(3)
    for k in range(len(times) - 1):
        nodes = read_vtp(paths[k]).points[:5]
        now, _, _ = frames.sample(nodes, 1.25e-3, times[k])
        later, _, _ = frames.sample(nodes, 1.25e-3, times[k + 1])
        stretch = np.array([gaps[k] / gaps[-1], 1.0, gaps[-1] / gaps[k]])
        dt = times[k + 1] - times[k]
        predicted += (n - 1) / (2 * n) * dt * (weights @ (later - now)) * stretch
    measured = weights @ (_last_nodes(tmp_path / "series")[:5] - _last_nodes(tmp_path / "live")[:5])
    assert measured[0] == pytest.approx(predicted[0], rel=0.02)
    assert measured[2] == pytest.approx(predicted[2], rel=0.02)
    assert abs(measured[1]) < 1e-12


def test_restart_of_a_coupled_run_equals_the_uninterrupted_run(tmp_path):
    """A coupled run with a stack of 338 bundles in contact and a line bundle, stopped
    after 15 steps (checkpoint at step 10) and restarted: every history column equals the
    uninterrupted run's to within the flow solver's tolerance (rtol 1e-6, as the flow
    restart test; measured 2e-10 at most); the total drag on free bundles is a sum of node
    forces of ~0.1 N that cancels to round-off, compared with atol 1e-9 N."""
    flow_case = load_case(
        "linear_compression_3d",
        {"run.final_gap": 0.004, "output.interval": 0.1, "output.checkpoint_interval": 10},
    )
    bundle_case = load_case(
        "bundle_shear",
        {"line": [{"center": [0.03, 0.025, 0.0025], "angle": 0.0, "length": 0.005,
                   "elements": 4, "area": 3.1416e-8}],
         "stack": [{"origin": [0.005, 0.005, 0.001], "size": [0.02, 0.04, 0.003],
                    "volume_fraction": 0.02, "length": 0.005, "elements": 2,
                    "area": 3.1416e-8}],
         "interaction.enabled": True, "run.max_step": 0.005},
    )  # fmt: skip
    reference = run_flow_with_bundles(flow_case, bundle_case, tmp_path / "reference")
    assert reference.column("contact_pairs").max() > 100
    stopped = flow_case.model_copy(
        update={"run": flow_case.run.model_copy(update={"max_steps": 15})}
    )
    run_flow_with_bundles(stopped, bundle_case, tmp_path / "restarted")
    assert (tmp_path / "restarted" / "checkpoints" / "checkpoint_000010.h5").is_file()
    restarted = run_flow_with_bundles(flow_case, bundle_case, tmp_path / "restarted",
                                      restart=True)  # fmt: skip
    assert restarted.columns == reference.columns
    assert len(restarted.rows) == len(reference.rows)
    for name in reference.columns:
        atol = 1e-9 if name.startswith("drag_") else 0.0
        np.testing.assert_allclose(
            restarted.column(name), reference.column(name), rtol=1e-6, atol=atol,
            err_msg=name,
        )  # fmt: skip
    for collection in ("fields.pvd", "bundles.pvd"):
        text = (tmp_path / "restarted" / collection).read_text()
        assert text.count("<DataSet") == (tmp_path / "reference" / collection).read_text().count(
            "<DataSet"
        )
    assert restarted.summary["bundles"]["bundle_count"] == 338


def test_coupled_run_refuses_bundles_outside_the_charge_and_the_macro_table(tmp_path):
    flow_case = load_case("linear_compression_3d", {"run.final_gap": 0.004})
    outside = load_case(
        "bundle_shear",
        {"line": [{"center": [0.15, 0.025, 0.0025], "angle": 0.0, "length": 0.005,
                   "elements": 4, "area": 3.1416e-8}]},
    )  # fmt: skip
    with pytest.raises(FlowBundlesRunError, match="does not cover the bundles: 5 of 5 nodes"):
        run_flow_with_bundles(flow_case, outside, tmp_path)
    macro = load_case("bundle_shear", {"macro.enabled": True})
    with pytest.raises(FlowBundlesRunError, match=r"macro\.enabled"):
        run_flow_with_bundles(flow_case, macro, tmp_path)


def test_live_flow_is_the_plug_flow_of_one_step_between_the_molds():
    """A step of linear_compression_3d (frictionless plates, the stack filling x < 50 mm)
    after the compressible start-up (5 steps): LiveFlow samples the plug flow
    ``v = s / h (x e_x - z e_z)`` at cell centres inside the stack (the Gaussian average
    of a linear field over a symmetric neighbourhood is exact; measured within 0.14 %
    along x, where the compressible SMC is not quite plug flow, and 4e-6 along z), leaves
    points beyond the flow front uncovered, and its walls are the mold's lower plate and
    the upper one at the stroke the flow reaches at the end of the step."""
    from smcsim.coupling import LiveFlow
    from smcsim.simulation.flow import FlowRunModel, build_flow_model

    model = build_flow_model(load_case("linear_compression_3d"))
    run = FlowRunModel(model)
    state = run.initial_state()
    for _ in range(5):
        state = run.advance(state, run.prepare(state, 0.1))
    record = run.prepare(state, 0.1)
    after = run.advance(state, record)
    flow = state.flow
    live = LiveFlow.from_solution(
        record.solution, model.grid, model.mold, time=flow.time, stroke=flow.stroke,
        speed=record.speed,
    )  # fmt: skip
    inner = np.array([[0.021, 0.025, 0.00225], [0.031, 0.025, 0.00175], [0.011, 0.025, 0.00275]])
    velocity, viscosity, covered = live.sample(inner, np.full(3, 1.25e-3), flow.time)
    rate = record.speed / model.gap(flow.stroke)
    assert np.all(covered)
    np.testing.assert_allclose(velocity[:, 0], rate * inner[:, 0], rtol=3e-3)
    np.testing.assert_allclose(velocity[:, 2], -rate * inner[:, 2], rtol=1e-4)
    np.testing.assert_allclose(viscosity, 1e5, rtol=1e-12)  # Newtonian paste
    _, _, covered = live.sample(np.array([[0.07, 0.025, 0.002]]), np.array([1.25e-3]), flow.time)
    assert not covered[0]
    x, y = np.array([0.01, 0.04]), np.array([0.025, 0.025])
    lower, upper = live.walls(x, y, after.flow.time)
    np.testing.assert_allclose(lower, 0.0, atol=1e-15)
    np.testing.assert_allclose(upper, model.gap(after.flow.stroke), rtol=1e-14)
    assert after.flow.stroke > flow.stroke > 0.0 and live.time == flow.time
