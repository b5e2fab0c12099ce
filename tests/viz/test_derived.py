"""Entity mapping and derived signals (events, bus rates), against hand-computed expectations."""

from __future__ import annotations

import itertools

import numpy as np
import synth
from hypothesis import given, settings
from hypothesis import strategies as st

from telemetry.signals import CONTROLLER_SIGNALS, PLANT_SIGNALS, signal
from viz.derived import BITS_PER_FRAME, BusRates, EventDetector, RowDerived
from viz.entities import map_columns, ring_role

N = 20000
PLANT_ROWS = synth.expected("plant", N)


def test_every_interface_plant_column_has_a_known_entity() -> None:
    assert set(synth.INTERFACE_PLANT_COLUMNS) <= {s.name for s in PLANT_SIGNALS}
    series = map_columns("plant", synth.PLANT_COLUMNS)
    assert not any(s.path.startswith("/controller/") for s in series)
    assert all("[" in s.label and "]" in s.label for s in series)  # a unit (or count) in every name


def test_the_real_rings_columns_are_all_declared_once() -> None:
    """The columns the nodes really write are the declared ones: none falls back to /controller/<name>,
    and every entity path is declared once."""
    from emulator.nodes.plant import PlantNode
    from emulator.physics.kernel import PHYS_COLUMNS
    from firmware_model.qformats import TELEMETRY_FIELDS
    from telemetry.signals import controller_columns

    ctrl_cols = controller_columns(TELEMETRY_FIELDS)
    assert [s.name for s in CONTROLLER_SIGNALS] == ctrl_cols
    assert PlantNode.columns == [s.name for s in PLANT_SIGNALS]
    assert " ".join(PHYS_COLUMNS) in " ".join(PlantNode.columns)  # the kernel's block, in its order
    taken: set[str] = set()
    for role, cols in (("plant", PlantNode.columns), ("ctrl", ctrl_cols)):
        for s in map_columns(role, cols, taken, torque_from_eso=True):
            decl = signal(role, s.column)
            assert decl is not None and s.path == decl.path, f"{role} column {s.column!r} is not declared"
            assert s.label == decl.legend and f"[{decl.note or decl.unit}]" in s.label


def test_two_rings_never_share_a_path_and_unknown_columns_go_to_controller() -> None:
    taken: set[str] = set()
    plant = map_columns(ring_role("r-plant", synth.PLANT_COLUMNS), synth.PLANT_COLUMNS, taken)
    ctrl = map_columns(ring_role("r-ctrl", synth.CTRL_COLUMNS), synth.CTRL_COLUMNS, taken)
    paths = [s.path for s in plant + ctrl]
    assert len(paths) == len(set(paths))
    by_col = {s.column: s.path for s in ctrl}
    assert by_col["exec_us"] == "/timing/ctrl/exec_us"
    assert by_col["rx_bad"] == "/bus/dropped/ctrl_rx_bad"
    assert by_col["mystery_gain"] == "/controller/mystery_gain"
    assert by_col["eso_w"] == "/speed/eso"
    assert by_col["gain"] == "/controller/adaptive_gain"
    assert by_col["eso_d"] == "/load/eso_raw"  # raw ESO estimate: no N·m estimate and no inertia
    converted = {s.column: s.path for s in map_columns("ctrl", synth.CTRL_COLUMNS, torque_from_eso=True)}
    assert "eso_d" not in converted  # T̂_L [N·m] (viz/derived.py) is recorded instead
    assert not {"t_recv_us", "t_send_us"} & set(converted)  # absolute clocks: signals.parquet only
    assert ring_role("whatever", synth.CTRL_COLUMNS) == "ctrl"
    assert ring_role("whatever", synth.PLANT_COLUMNS) == "plant"


def test_row_derived_timing_and_torque_of_the_controller_ring() -> None:
    n = 3000
    rows = synth.expected("ctrl", n)
    k = np.arange(n)
    d = RowDerived("ctrl", synth.CTRL_COLUMNS, inertia=synth.J, ts=1e-4)
    half = [dict((s.path, v) for s, v in d.compute(np.ascontiguousarray(part.T))) for part in (rows[:1234],
                                                                                              rows[1234:])]
    got = {p: np.concatenate([h[p] for h in half]) for p in half[0]}
    np.testing.assert_allclose(got["/timing/ctrl/rx_after_tk_us"], 5.0 + k % 17, atol=1e-6)
    send = 5.0 + k % 17 + np.where(k % 251 == 0, 120.0, 12.0 + k % 5)
    np.testing.assert_allclose(got["/timing/ctrl/send_after_tk_us"], send, atol=1e-6)
    np.testing.assert_array_equal(got["/timing/misses/ctrl/deadline_misses"], np.cumsum(send > 100.0))
    eso_d = rows[:, synth.CTRL_COLUMNS.index("eso_d")]
    np.testing.assert_array_equal(got["/load/eso"], -synth.J * eso_d)
    assert RowDerived("plant", synth.PLANT_COLUMNS).items == []


def test_controller_timing_follows_a_plant_that_skipped_periods() -> None:
    """A plant that skipped periods starts tick k later than T0 + k·Ts: the derived times and the
    deadline misses are measured from its real tick starts, and the misses equal the run folder's
    count (emulator.run.runfolder.controller_timing, the second implementation)."""
    from emulator.run.runfolder import controller_timing

    n = 4000
    rows = synth.expected("ctrl", n)
    k = np.arange(n)
    rng = np.random.default_rng(7)
    slip_us = 100.0 * np.cumsum(rng.random(n) < 0.01)  # a skipped period now and then
    starts = 1e6 * rows[:, synth.CTRL_COLUMNS.index("t")] + slip_us + rng.uniform(0, 30, n)
    recv = starts + 5.0 + k % 17
    send = recv + np.where(k % 97 == 0, 160.0, 12.0 + k % 5)
    rows[:, synth.CTRL_COLUMNS.index("t_recv_us")] = recv
    rows[:, synth.CTRL_COLUMNS.index("t_send_us")] = send
    nxt = np.append(starts[1:], starts[-1] + 100.0)
    d = RowDerived("ctrl", synth.CTRL_COLUMNS, ts=1e-4)
    got: dict[str, list[np.ndarray]] = {}
    for a, b in ((0, 1500), (1500, n)):
        for s, v in d.compute(np.ascontiguousarray(rows[a:b].T), starts[a:b], nxt[a:b]):
            got.setdefault(s.path, []).append(v)
    out = {p: np.concatenate(v) for p, v in got.items()}
    np.testing.assert_allclose(out["/timing/ctrl/rx_after_tk_us"], 5.0 + k % 17, atol=1e-6)
    sig = {"t_start_us": starts, "ctrl_t_recv_us": recv, "ctrl_t_send_us": send,
           "ctrl_processed": np.ones(n, bool), "ctrl_exec_us": send - recv}
    want = np.cumsum(controller_timing(sig, 1e-4)["deadline_miss"])
    assert want[-1] > n // 97 // 2  # the case has misses to count
    np.testing.assert_array_equal(out["/timing/misses/ctrl/deadline_misses"], want)


def test_bus_rate_series_are_what_feed_produces() -> None:
    rates = BusRates(synth.PLANT_COLUMNS, "plant")
    fed = rates.feed(PLANT_ROWS[:400]) + rates.feed(PLANT_ROWS[400:800])
    names = [s.path for s in rates.series()]
    assert [r.path for r in fed] == names * 2
    assert [s.label for s in rates.series()] == [r.label for r in fed[: len(names)]]


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(1, N - 1), max_size=12))
def test_events_are_found_once_wherever_the_batches_split(cuts: list[int]) -> None:
    det = EventDetector(synth.PLANT_COLUMNS)
    edges = [0, *sorted(set(cuts)), N]
    got = []
    for a, b in itertools.pairwise(edges):
        got += [(e.k, e.text) for e in det.feed(PLANT_ROWS[a:b])]
    assert sorted(got) == synth.expected_events(N)


def test_bus_rates_from_cumulative_counters() -> None:
    rates = BusRates(synth.PLANT_COLUMNS, "plant")
    out = rates.feed(PLANT_ROWS[:400]) + rates.feed(PLANT_ROWS[400:800])
    by = {}
    for r in out:
        by.setdefault(r.path, []).append(r)
    # rx_frames = k + 1 at 10 kHz: 10 000 frames/s in both batches.
    assert [round(r.value, 6) for r in by["/bus/rate/plant/rx_frames"]] == [10000.0, 10000.0]
    tx = 2 * 10000.0 + 10.0  # 2 frames per tick + the 10 Hz status; tx_dropped = k // 3000 is 0 here
    assert [round(r.value, 6) for r in by["/bus/rate/plant/tx_estimate"]] == [tx, tx]
    load = by["/bus/load/plant"][-1]
    assert load.k == 799
    assert abs(load.value - 100.0 * (10000.0 + tx) * BITS_PER_FRAME / 1e6) < 1e-6
    assert not BusRates(synth.CTRL_COLUMNS, "ctrl").active


def test_the_docs_ring_table_is_the_declarations() -> None:
    from pathlib import Path

    from telemetry.signals import markdown_table

    doc = (Path(__file__).resolve().parents[2] / "docs" / "interfaces.md").read_text()
    assert markdown_table() in doc
