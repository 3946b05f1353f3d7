"""Edges between nodes (`brahma.blocks.remote`): one diagram built in one process, and the same
diagram built as two nodes' parts over a transport, give the same samples in lockstep; the
newest-sample mode measures the lag; what cannot be given is an error naming the edge."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.split_diagram import TAPS, InMemoryEdges, example_builder, step_tick

from brahma.blocks.remote import RemoteEdgeError
from brahma.errors import ConfigError

TICKS = 200


def _taps(diagram, names):
    return {n: diagram.taps[n].read_since(0) for n in names}


def test_a_split_diagram_in_lockstep_equals_the_one_process_run_sample_for_sample():
    whole = example_builder().build()
    for k in range(TICKS):
        step_tick(whole, k)
    edges = InMemoryEdges()
    a = example_builder().build(node="a", edges=edges, wait_s=1.0)
    b = example_builder().build(node="b", edges=edges, wait_s=1.0)
    assert [t.name for t in a.tasks] == ["fast"] and [t.name for t in b.tasks] == ["slow"]
    assert set(a.taps.names()) == {"src", "gain"} and set(b.taps.names()) == {"lp", "echo"}
    assert set(a.params.names()) == {"gain.k"}
    assert set(b.params.names()) == {"lp.tau_s", "echo.k"}
    for k in range(TICKS):
        step_tick(a, k)
        step_tick(b, k)
    ref = _taps(whole, TAPS)
    got = _taps(a, ("src", "gain")) | _taps(b, ("lp", "echo"))
    for name in TAPS:
        assert np.array_equal(got[name].ticks, ref[name].ticks), name
        assert np.array_equal(got[name].values, ref[name].values), name
    assert np.any(ref["gain"].values != 0.0)  # the loop carried something
    # b -> a was read one slow period late, as the mailbox between tasks is in one process
    assert a.edge_lag(a.task("fast").blocks[1].input("u")).max_ticks == \
        whole.edge_lag(whole.task("fast").blocks[1].input("u")).max_ticks == 4


def test_a_lost_sample_in_lockstep_is_an_error_naming_the_edge():
    edges = InMemoryEdges()
    a = example_builder().build(node="a", edges=edges, wait_s=1.0)
    b = example_builder().build(node="b", edges=edges, wait_s=1.0)
    step_tick(a, 0)
    step_tick(b, 0)
    for k in range(1, 5):
        step_tick(a, k)
    queue = edges.queues["edge/src/y"][0]
    assert [t for _, t in queue.items] == [1, 2, 3, 4]
    queue.items.pop()  # the sample of tick 4 never arrives; the next one does
    edges.senders["edge/src/y"].send(np.zeros(2), 5)
    with pytest.raises(RemoteEdgeError, match=r"edge/src/y: the sample stamped 4 was lost "
                                              r"\(received 5 next; reader tick 4\)"):
        step_tick(b, 4)
    b2 = example_builder().build(node="b", edges=InMemoryEdges(), wait_s=0.01)
    with pytest.raises(RemoteEdgeError, match=r"edge/src/y: no sample stamped 0 within 0.01 s"):
        step_tick(b2, 0)


def test_the_newest_sample_mode_takes_what_arrived_and_measures_the_lag():
    edges = InMemoryEdges()
    a = example_builder().build(node="a", edges=edges)
    b = example_builder().build(node="b", edges=edges)
    for k in range(9):
        step_tick(a, k)  # a runs 9 ticks ahead before b's first step
    step_tick(b, 0)
    lp_in = b.task("slow").blocks[0].input("u")
    lag = b.edge_lag(lp_in)
    assert lag.count == 1 and lag.min_ticks == 0 - 8  # it read the newest: tick 8's sample
    assert [r.received for r in b.received] == [1, 1]  # lp's and echo's: the 8 older skipped
    step_tick(b, 4)  # nothing new: the same sample again
    assert b.edge_lag(lp_in).histogram == {-8: 1, -4: 1}


def test_a_received_sample_of_the_wrong_shape_is_refused():
    edges = InMemoryEdges()
    b = example_builder().build(node="b", edges=edges)
    edges.sender("edge/src/y", None).send(np.zeros(3), 0)
    with pytest.raises(RemoteEdgeError, match=r"edge/src/y: expected 2 x float64, received "
                                              r"float64 of shape \(3,\)"):
        step_tick(b, 0)


def test_building_one_node_needs_a_transport_and_its_own_blocks():
    with pytest.raises(ConfigError, match=r"src.y -> lp.u crosses nodes.*edges="):
        example_builder().build(node="b")
    with pytest.raises(ConfigError, match="no block runs on node 'c'"):
        example_builder().build(node="c", edges=InMemoryEdges())
    with pytest.raises(ConfigError, match=r"'lp\.tau_s' belongs to block 'lp', which runs on node "
                                          "'b'"):
        example_builder().build(node="a", edges=InMemoryEdges(), initial={"lp.tau_s": 0.01})
    b = example_builder()
    assert b.node_of("src") == "a" and b.node_of("lp") == "b"
    whole = b.build(initial={"lp.tau_s": 0.01})  # no node: every block here, no transport
    assert {t.name for t in whole.tasks} == {"fast", "slow"} and whole.received == ()
