"""Stream bookkeeping: blocks, sequence gaps, assembly, pacing, credits (no ROS)."""

import math

import numpy as np
import pytest

from railvib_ros import stream


def test_blocks_cover_record_exactly_once():
    # 1050 samples in blocks of 100: 10 full blocks and one of 50
    sl = stream.block_slices(1050, 100)
    assert len(sl) == stream.n_blocks(1050, 100) == 11
    covered = np.zeros(1050, int)
    for s in sl:
        covered[s] += 1
    assert np.all(covered == 1)
    assert stream.block_size(10, 1050, 100) == 50
    assert stream.block_size(11, 1050, 100) == 0
    assert stream.n_blocks(1000, 100) == 10


def test_bad_block_length_rejected():
    with pytest.raises(ValueError, match="block_length"):
        stream.n_blocks(10, 0)


def test_pass_seed_is_base_plus_index():
    assert [stream.pass_seed(7, i) for i in range(3)] == [7, 8, 9]
    with pytest.raises(ValueError):
        stream.pass_seed(7, -1)


def test_stamp_round_trip_to_nanosecond():
    # a 2025 date in float seconds keeps ~0.2 µs: the stamp is that float, to the ns
    sec, ns = stream.to_stamp(1765531200.123456789)
    assert sec == 1765531200 and abs(ns - 123456789) < 300
    assert stream.from_stamp(*stream.to_stamp(12.5)) == 12.5
    assert stream.to_stamp(0.9999999999) == (1, 0)


def test_sequence_gap_detected_and_marks_incomplete():
    tr = stream.SequenceTracker(6)
    assert tr.check(0).kind == "ok"
    assert tr.check(1).kind == "ok"
    st = tr.check(3)
    assert st.kind == "gap" and st.missing == (2,)
    assert not tr.complete
    assert tr.check(3).kind == "old"          # duplicate
    assert tr.check(2).kind == "old"          # late arrival of a block given up on
    assert tr.check(6).kind == "beyond"
    assert tr.check(4).kind == "ok"
    tr.finish()                               # block 5 never came
    assert tr.missing == [2, 5]


def test_join_mid_pass_by_is_reported():
    tr = stream.SequenceTracker(10)
    st = tr.check(4)
    assert st.kind == "first_late" and st.missing == (0, 1, 2, 3)


def test_assembler_reassembles_record_and_leaves_lost_block_zero():
    rng = np.random.default_rng(1)
    rec = rng.standard_normal((1050, 3))
    info = stream.PassByInfo(id=5, n_samples=1050, block_length=100, sample_rate=1000.0)
    asm = stream.BlockAssembler(info, 3)
    for k, s in enumerate(stream.block_slices(1050, 100)):
        if k == 4:
            continue
        asm.add(k, rec[s], last=(k == 10))
    assert asm.finished
    assert not asm.finish()
    assert asm.tracker.missing == [4]
    np.testing.assert_array_equal(asm.data[:400], rec[:400])
    np.testing.assert_array_equal(asm.data[400:500], 0.0)
    np.testing.assert_array_equal(asm.data[500:], rec[500:])


def test_assembler_complete_and_upstream_flag():
    info = stream.PassByInfo(id=1, n_samples=200, block_length=100, sample_rate=100.0)
    asm = stream.BlockAssembler(info, 1)
    asm.add(0, np.ones((100, 1)))
    assert not asm.finished and asm.samples_received == 100
    asm.add(1, np.ones((100, 1)), last=True)
    assert asm.finish()
    asm2 = stream.BlockAssembler(info, 1)
    asm2.add(0, np.ones((100, 1)), upstream_complete=False)
    asm2.add(1, np.ones((100, 1)), last=True)
    assert not asm2.finish()


def test_assembler_rejects_wrong_block_shape():
    info = stream.PassByInfo(id=1, n_samples=150, block_length=100, sample_rate=100.0)
    asm = stream.BlockAssembler(info, 2)
    with pytest.raises(stream.MalformedBlock) as e:
        asm.add(1, np.ones((100, 2)))         # last block must hold 50
    assert e.value.reason == "size"
    assert asm.n_received == 0


def test_check_block_reasons():
    good = stream.check_block(np.arange(6.0), 3, 2)
    assert good.shape == (3, 2) and good[1, 0] == 2.0   # row-major (samples, channels)
    with pytest.raises(stream.MalformedBlock) as e:
        stream.check_block(np.arange(5.0), 3, 2)
    assert e.value.reason == "size"
    with pytest.raises(stream.MalformedBlock) as e:
        stream.check_block([0.0, np.nan, 1.0, 2.0, 3.0, 4.0], 3, 2)
    assert e.value.reason == "nan"
    with pytest.raises(stream.MalformedBlock) as e:
        stream.check_block(np.arange(6.0), 3, 2, expected_n_samples=4)
    assert e.value.reason == "length"


def test_pass_by_info_times():
    info = stream.PassByInfo(id=2, n_samples=1050, block_length=100, sample_rate=1000.0,
                             start_time=10.0)
    assert info.n_blocks == 11
    assert info.record_time == pytest.approx(1.05)
    assert info.end_time == pytest.approx(11.05)
    assert info.block_start_time(3) == pytest.approx(10.3)
    with pytest.raises(ValueError, match="sample_rate"):
        stream.PassByInfo(id=2, n_samples=10, block_length=1, sample_rate=0.0)


def test_sim_clock_paces_at_real_time_factor():
    c = stream.SimClock(2.0, wall_epoch=100.0, sim_epoch=0.0)
    assert c.now(101.0) == pytest.approx(2.0)
    assert c.wall_at(3.0) == pytest.approx(101.5)
    # the next pass-by never starts in the past, nor before the previous one ended
    assert c.next_start(1.0, wall=101.0) == pytest.approx(2.0)
    assert c.next_start(5.0, wall=101.0) == pytest.approx(5.0)
    live = stream.SimClock(1.0, wall_epoch=1e9)
    assert live.now(1e9 + 3.0) == pytest.approx(1e9 + 3.0)   # rtf 1: sim time is wall time
    fast = stream.SimClock(0.0, wall_epoch=50.0)
    assert fast.wall_at(1e12) == -math.inf
    assert fast.next_start(60.0, wall=1e6) == 60.0


def test_credit_window_bounds_blocks_in_flight():
    w = stream.CreditWindow(3)
    for k in range(3):
        w.sent(0, k)
    assert not w.open and w.in_flight == 3
    w.ack(0, 0)
    assert w.open and w.in_flight == 2
    w.ack(9, 9)                                # unknown block: ignored
    assert w.in_flight == 2
    w.sent(1, 0)
    w.ack(1, 0)                                # acknowledges everything before too
    assert w.in_flight == 0
    for k in range(100):
        w.sent(2, k)
        w.ack(2, k)
    assert w.in_flight == 0 and len(w._index) <= 12


def test_counters_and_summary():
    c = stream.Counters("dropped_nan", "gaps")
    c.inc("gaps")
    c.inc("dropped_size", 2)
    assert c["gaps"] == 1 and c["dropped_size"] == 2 and c["nothing"] == 0
    assert c.summary() == "dropped_nan=0 dropped_size=2 gaps=1"


def test_overall_level_is_energy_sum():
    # two equal bands: +3.01 dB
    assert stream.overall_level([60.0, 60.0]) == pytest.approx(60.0 + 10 * math.log10(2))


def test_summary_names_receivers_and_flags_incomplete():
    b = [stream.BandSummary("r8", np.array([10.0, 12.5]), np.array([50.0, 61.0]), True, 8.0),
         stream.BandSummary("r16", np.array([10.0, 12.5]), np.array([40.0, 41.0]), False)]
    s = stream.summarise_pass_by(3, b)
    assert "pass-by 3" in s and "r8 (8 m)" in s and "peak  61.0 dB at 12.5 Hz" in s
    assert s.count("INCOMPLETE") == 1


def test_summary_gives_the_reason_of_an_incomplete_pass_by():
    # the reason the message carries (OctaveBands.incomplete_reason), not a fixed label
    b = [stream.BandSummary("a", np.array([10.0]), np.array([50.0]), False, 8.0, "conflict"),
         stream.BandSummary("b", np.array([10.0]), np.array([50.0]), False, 8.0,
                            "gap,publishers"),
         stream.BandSummary("c", np.array([10.0]), np.array([50.0]), False, 8.0)]
    lines = stream.summarise_pass_by(0, b).splitlines()
    assert lines[1].endswith("INCOMPLETE (conflict)")
    assert lines[2].endswith("INCOMPLETE (gap,publishers)")
    assert lines[3].endswith("INCOMPLETE (reason not given)")
    assert "blocks lost" not in "\n".join(lines)


def test_sparse_block_convolver_equals_offline_convolution():
    # forces that move along the sleepers like a train (zero elsewhere), fed in blocks of
    # irregular size, against coupling.convolve of the whole record: only rounding differs
    from railvib_ros.chain.coupling import BlockConvolver, convolve
    rng = np.random.default_rng(3)
    n_t, n_s, n_rec, n_taps = 700, 40, 3, 150
    forces = np.zeros((n_t, n_s))
    for n in range(n_t):
        c = int(n / n_t * n_s)
        forces[n, max(0, c - 4):c + 4] = rng.standard_normal(min(n_s, c + 4) - max(0, c - 4))
    forces[300:380] = 0.0                      # a quiet stretch: no active sleeper at all
    h = rng.standard_normal((n_taps, n_s, n_rec)) * np.exp(-np.arange(n_taps) / 40.0)[
        :, None, None]
    ref = convolve(forces, h)
    sbc = stream.SparseBlockConvolver(h, block_length=64)
    out, n = [], 0
    for size in [64, 10, 1, 64, 33] * 20:
        if n >= n_t:
            break
        out.append(sbc.process(forces[n:n + size]))
        n += size
    v = np.vstack(out)
    assert v.shape == ref.shape
    np.testing.assert_allclose(v, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    # and the coupling module's own block convolver agrees
    bc = BlockConvolver(h)
    v2 = np.vstack([bc.process(forces[k:k + 64]) for k in range(0, n_t, 64)])
    np.testing.assert_allclose(v, v2, rtol=0, atol=1e-12 * np.abs(ref).max())
    sbc.reset()
    np.testing.assert_allclose(sbc.process(forces[:64]), ref[:64], atol=1e-12 * np.abs(ref).max())
    with pytest.raises(ValueError, match="block_length"):
        sbc.process(forces[:65])


def test_sparse_convolver_with_scattered_loaded_sleepers():
    """Loaded sleepers far apart (zero columns between them) still sum exactly."""
    rng = np.random.default_rng(4)
    n_t, n_s, n_rec, n_taps = 300, 25, 2, 80
    forces = np.zeros((n_t, n_s))
    forces[:, [1, 12, 23]] = rng.standard_normal((n_t, 3))
    forces[150:, 12] = 0.0
    h = rng.standard_normal((n_taps, n_s, n_rec))
    # the direct sum in the time domain (independent of any FFT)
    ref = np.array([[sum(np.convolve(forces[:, i], h[:, i, r])[:n_t] for i in range(n_s))
                     for r in range(n_rec)]]).reshape(n_rec, n_t).T
    sbc = stream.SparseBlockConvolver(h, block_length=50)
    v = np.vstack([sbc.process(forces[k:k + 50]) for k in range(0, n_t, 50)])
    np.testing.assert_allclose(v, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_sparse_convolver_pair_equals_two_separate_convolutions():
    """process_pair (one pass over the responses for two streams) = two process() calls.

    Reference: the direct time-domain sum of each stream (np.convolve), as above; the second
    stream is the first one windowed, whose loaded span differs at the record's ends.
    """
    rng = np.random.default_rng(5)
    n_t, n_s, n_rec, n_taps = 260, 20, 3, 70
    forces = np.zeros((n_t, n_s))
    forces[:, 4:11] = rng.standard_normal((n_t, 7))
    w = np.hanning(n_t)[:, None]
    h = rng.standard_normal((n_taps, n_s, n_rec))

    def direct(f):
        return np.array([[sum(np.convolve(f[:, i], h[:, i, r])[:n_t] for i in range(n_s))
                          for r in range(n_rec)]]).reshape(n_rec, n_t).T
    sbc = stream.SparseBlockConvolver(h, block_length=40)
    twin = sbc.twin()
    out = [sbc.process_pair(forces[k:k + 40], twin, (forces * w)[k:k + 40])
           for k in range(0, n_t, 40)]
    for j, f in enumerate((forces, forces * w)):
        v = np.vstack([o[j] for o in out])
        ref = direct(f)
        np.testing.assert_allclose(v, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    other = stream.SparseBlockConvolver(h, block_length=40)
    with pytest.raises(ValueError, match="twin"):
        sbc.process_pair(forces[:40], other, forces[:40])


def test_pending_buffer_releases_in_order_and_expires():
    buf = stream.PendingBuffer(max_age=2.0, max_items=3)
    assert buf.add(5, "a", now=0.0) == []
    buf.add(6, "x", now=0.5)
    buf.add(5, "b", now=1.0)
    assert buf.pop(5) == ["a", "b"] and len(buf) == 1
    assert buf.expire(now=2.4) == []              # "x" is 1.9 s old
    assert buf.expire(now=2.6) == [(6, "x")] and len(buf) == 0
    for k in range(3):
        buf.add(k, k, now=10.0)
    assert buf.add(9, 9, now=10.0) == [(0, 0)]     # size limit pushes out the oldest
    assert buf.pop(0) == [] and buf.pop(9) == [9]


@pytest.mark.parametrize("lead", [0, 37, 100, 250])
def test_lead_aligner_undoes_the_lead_in_the_input_blocks(lead):
    # a "convolver" that only delays by `lead` samples: the aligner must give the input
    # back, block for block, once `remaining` zeros have been pushed after the last block
    rng = np.random.default_rng(lead)
    n, block, ch = 1050, 100, 2
    x = rng.standard_normal((n, ch))
    delayed = np.vstack([np.zeros((lead, ch)), x])       # output sample j = x[j - lead]
    al = stream.LeadAligner(lead, n, block, ch)
    got = []
    pos = 0
    for s in stream.block_slices(n, block):
        got += al.push(delayed[pos:pos + (s.stop - s.start)])
        pos += s.stop - s.start
    while al.remaining:
        k = min(block, al.remaining)
        got += al.push(delayed[pos:pos + k])
        pos += k
    assert al.done
    assert [k for k, _ in got] == list(range(11))
    assert [b.shape[0] for _, b in got] == [100] * 10 + [50]
    np.testing.assert_array_equal(np.vstack([b for _, b in got]), x)


@pytest.mark.parametrize("name,flat", [("hann", 0.0), ("tukey", 0.6), ("rectangular", 0.0)])
def test_windowed_blocks_through_a_twin_convolver_give_the_padded_analysis_record(name, flat):
    # what ground_propagation streams on geophones/analysis: each force block times the
    # record's window at its offsets, through a second convolver of the same responses,
    # re-blocked to the analysis record (lead 0: the raw output), zero input after the
    # last block until the record is full = convolve() of the windowed forces padded by
    # the lead before and to n_fft after (test_hybrid's construction, PSD = S_vv)
    from railvib_ros.chain.coupling import convolve, window
    rng = np.random.default_rng(3)
    n_t, n_s, n_rec, n_taps, lead, bl = 530, 6, 3, 80, 20, 64
    forces = rng.standard_normal((n_t, n_s))
    forces[:, 0] = 0.0
    h = rng.standard_normal((n_taps, n_s, n_rec))
    n_fft = n_t + n_taps + 7
    info = stream.PassByInfo(id=1, n_samples=n_t, block_length=bl, sample_rate=100.0,
                             start_time=5.0, window=name, window_flat_fraction=flat)
    ainfo = stream.analysis_info(info, n_fft, lead)
    assert ainfo.n_samples == n_fft and ainfo.start_time == pytest.approx(5.0 - 0.2)
    assert ainfo.block_length == bl and ainfo.window == name
    conv = stream.SparseBlockConvolver(h, bl)
    aconv = conv.twin()
    assert aconv._H is conv._H
    bw = stream.BlockWindow(name, n_t, flat)
    aligner = stream.LeadAligner(0, n_fft, bl, n_rec)
    out = []
    for sl in stream.block_slices(n_t, bl):
        conv.process(forces[sl])             # the sensor stream's state is separate
        out += aligner.push(aconv.process(bw.apply(forces[sl], sl.start)))
    while aligner.remaining:
        out += aligner.push(aconv.process(np.zeros((min(bl, aligner.remaining), n_s))))
    assert [k for k, _ in out] == list(range(ainfo.n_blocks))
    v = np.vstack([b for _, b in out])
    w = window(name, n_t, flat)
    padded = np.vstack([np.zeros((lead, n_s)), forces * w[:, None],
                        np.zeros((n_fft - n_t - lead, n_s))])
    np.testing.assert_allclose(v, convolve(padded, h, lead), atol=1e-10)
    with pytest.raises(ValueError):
        bw.apply(forces[:10], n_t - 5)
    with pytest.raises(ValueError):
        stream.analysis_info(info, n_t + lead - 1, lead)


class _Log:
    """Stands in for a node's logger: records (level, throttled, text)."""

    def __init__(self):
        self.lines = []

    def __call__(self, text, level="warning", throttle=False):
        self.lines.append((level, throttle, text))


def _intake(**kwargs):
    counters = stream.Counters()
    log = _Log()
    return stream.BlockIntake(counters, log, **kwargs), counters, log


def test_intake_parks_blocks_ahead_of_their_announcement():
    intake, c, log = _intake(hold=10.0)
    assert intake.announced(3, 0, "blk0", now=0.0) is None
    assert intake.announced(3, 1, "blk1", now=0.1) is None
    assert c.as_dict() == {} and log.lines == []          # parked, not dropped
    renewed, parked = intake.announce(3, "info3")
    assert not renewed and parked == ["blk0", "blk1"]     # in arrival order
    assert intake.announced(3, 2, "blk2", now=0.2) == "info3"
    assert intake.announce(3, "info3") == (False, [])     # the same announcement again


def test_intake_drops_blocks_never_announced():
    intake, c, log = _intake(hold=10.0, noun="velocity block")
    intake.announce(5, "info5")
    # older than every announced pass-by: its announcement never will come
    assert intake.announced(4, 7, "old", now=0.0) is None
    assert c["dropped_unknown_pass_by"] == 1
    assert log.lines == [("warning", True,
                          "velocity block 7 of unannounced pass-by 4 dropped")]
    # newer: held for 10 s, then dropped with its own sequence number
    assert intake.announced(6, 2, "new", now=1.0) is None
    intake.expire(now=10.5)
    assert c["dropped_unknown_pass_by"] == 1
    intake.expire(now=11.5)
    assert c["dropped_unknown_pass_by"] == 2
    assert log.lines[-1][2] == "velocity block 2 of unannounced pass-by 6 dropped"
    assert intake.announce(6, "info6") == (False, [])     # nothing left parked


def test_intake_remembers_the_latest_announcements():
    intake, c, _ = _intake(keep=3)
    for pid in range(5):
        intake.announce(pid, f"info{pid}")
    assert sorted(intake.passes) == [2, 3, 4]
    assert intake.announced(1, 0, "b", now=0.0) is None   # forgotten: unknown now
    assert c["dropped_unknown_pass_by"] == 1
    assert intake.announced(2, 0, "b", now=0.0) == "info2"


def test_intake_counts_malformed_blocks_by_reason():
    intake, c, log = _intake()

    def check(values):
        return stream.check_block(values, 2, 2)

    assert intake.valid(8, 3, check, [1.0, 2.0, 3.0]) is None
    assert intake.valid(8, 4, check, [1.0, np.nan, 3.0, 4.0]) is None
    assert c["dropped_size"] == 1 and c["dropped_nan"] == 1
    assert log.lines[1][:2] == ("warning", True)
    assert log.lines[1][2].startswith("pass-by 8 block 4 dropped: nan: ")
    np.testing.assert_array_equal(intake.valid(8, 5, check, [1.0, 2.0, 3.0, 4.0]),
                                  [[1.0, 2.0], [3.0, 4.0]])
    assert len(c.as_dict()) == 2                           # a good block counts nothing


def test_intake_skips_a_pass_by_joined_mid_stream_until_announced_anew():
    intake, c, log = _intake()
    intake.announce(2, "info2")
    assert intake.starts(2, 0) and intake.skipping is None and c.as_dict() == {}
    assert not intake.starts(2, 4)
    assert intake.skipping == 2 and c["dropped_mid_pass_by"] == 1
    assert log.lines == [("warning", False,
                          "joined pass-by 2 at block 4: skipping to the next pass-by")]
    # the producer restarted: pass-by 2 is another stream, no longer skipped
    renewed, _ = intake.announce(2, "info2 again")
    assert renewed and intake.skipping is None
    assert log.lines[-1] == ("info", False, "pass-by 2 announced anew: a new stream")


def test_intake_drops_old_blocks_and_counts_gaps():
    intake, c, log = _intake(gap_note="results of this pass-by are marked incomplete")
    tr = stream.SequenceTracker(6)
    assert intake.in_sequence(1, 0, tr.check(0))
    assert intake.in_sequence(1, 3, tr.check(3), "velocity ")
    assert c["gaps"] == 1 and c["blocks_lost"] == 2
    assert log.lines == [("warning", False, "pass-by 1: sequence gap, velocity blocks [1, 2] "
                          "lost; results of this pass-by are marked incomplete")]
    assert not intake.in_sequence(1, 3, tr.check(3))      # duplicate
    assert not intake.in_sequence(1, 6, tr.check(6))      # past the end
    assert c["dropped_old"] == 2 and c["gaps"] == 1
    assert log.lines[-1] == ("warning", True, "pass-by 1 block 6 dropped (beyond)")


def test_analysis_stream_stamps_are_integer_nanoseconds_on_the_sample_grid():
    """Block k of the analysis stream starts at start - lead + k·block exactly, in ns.

    Float seconds near 1.8e9 s resolve only 2.4e-7 s (observed: stamps ±128 ns off the
    grid); the reference here is integer arithmetic: 1000 Hz → 1e6 ns per sample.
    """
    start_ns = 1_797_493_531_123_456_789
    info = stream.PassByInfo(id=3, n_samples=5760, block_length=100, sample_rate=1000.0,
                             start_time=start_ns * 1e-9, start_ns=start_ns)
    ainfo = stream.analysis_info(info, 10000, 500)
    for k in (0, 1, 57, 99):
        assert ainfo.block_start_ns(k) == start_ns - 500 * 10 ** 6 + k * 100 * 10 ** 6
    # without start_ns the float start time is rounded once, to the nanosecond
    assert stream.PassByInfo(id=1, n_samples=10, block_length=5, sample_rate=1000.0,
                             start_time=12.5).start_ns == 12_500_000_000


def test_site_summary_says_which_train_each_event_is_and_which_were_missed():
    """Hand-made events: a train found at both stations, one missed at S01, a false event."""
    from railvib_ros.stream import SiteEvent, summarise_site
    z = ("geophone_00m", "z")
    events = [SiteEvent("S00", 0, 10.0, 20.0, (0,), {z: [60.0, 60.0]}),
              SiteEvent("S01", 0, 10.5, 20.5, (0,), {("geophone_08m", "z"): [50.0]}),
              SiteEvent("S00", 1, 40.0, 50.0, (1,), {z: [70.0]}, False, "gap"),
              SiteEvent("S01", 1, 70.0, 71.0, (), {("geophone_08m", "z"): [40.0]})]
    trains = {0: ("passenger", 30.0, 12.0, 18.0), 1: ("freight", 22.0, 41.0, 49.0)}
    lines = summarise_site(events, trains).splitlines()
    assert lines[0] == ("site: 2 train(s) in the ground truth, 4 event(s) detected at "
                        "2 station(s)")
    # energy sum of two 60 dB bands: 60 + 10 lg 2
    assert lines[1] == ("  S00 event 0: 10.00-20.00 s, train 0; loudest geophone_00m z "
                        f"{60 + 10 * math.log10(2):5.1f} dB re 1e-9 m/s")
    assert lines[2].endswith("train 1; loudest geophone_00m z  70.0 dB re 1e-9 m/s"
                             "  INCOMPLETE (gap)")
    assert lines[4].startswith("  S01 event 1: 70.00-71.00 s, NO TRAIN;")
    assert lines[5] == "  train 0 (passenger, 30 m/s, 12.00-18.00 s): found at S00, S01"
    assert lines[6] == ("  train 1 (freight, 22 m/s, 41.00-49.00 s): found at S00; "
                        "missed at S01")
    assert lines[7] == "  1 event(s) overlapping no train: S01 event 1"
