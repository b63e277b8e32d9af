"""Stream bookkeeping of the node graph (pure numpy, no ROS).

A pass-by record of ``n_samples`` samples is streamed as blocks of ``block_length``
samples (the last block may be shorter), numbered 0, 1, ... within the pass-by. The nodes
use the pieces here, one module per job, all importable from ``railvib_ros.stream``:

* :mod:`~railvib_ros.stream.blocks`: split a record into blocks (:func:`block_slices`),
  the announcement (:class:`PassByInfo`), validate an incoming block before touching it
  (:func:`check_block`, raising :class:`MalformedBlock` with the reason) and put the
  record back together (:class:`BlockAssembler`, which leaves lost blocks as zeros and
  says so); the seed of each pass-by (:func:`pass_seed`);
* :mod:`~railvib_ros.stream.sequence`: detect sequence gaps, duplicates and mid-pass-by
  joins (:class:`SequenceTracker`);
* :mod:`~railvib_ros.stream.clock`: convert between float seconds and ROS
  ``(sec, nanosec)`` stamps, pace a stream on a simulated clock (:class:`SimClock`) and
  bound the blocks in flight (:class:`CreditWindow`);
* :mod:`~railvib_ros.stream.convolution`: the block convolution of the forces
  (:class:`SparseBlockConvolver`) and the re-blocking of its late output
  (:class:`LeadAligner`);
* :mod:`~railvib_ros.stream.analysis`: the record's window applied block by block
  (:class:`BlockWindow`), the analysis stream (:func:`analysis_info`), summaries;
* :mod:`~railvib_ros.stream.intake`: take the blocks of a stream in, whatever the node
  does with them (:class:`BlockIntake`: announcements, blocks ahead of theirs, malformed
  blocks, mid-stream joins, gaps, and the one validation of every inbound message against
  the :class:`StreamLimits` of the node's scenario, conflicting duplicates) and count what
  was dropped (:class:`Counters`).
"""

from railvib_ros.stream.sequence import SeqStatus, SequenceTracker
from railvib_ros.stream.blocks import (
    BlockAssembler, MalformedBlock, PassByInfo, block_size, block_slices, check_block,
    n_blocks, pass_seed)
from railvib_ros.stream.clock import CreditWindow, SimClock, from_stamp, to_stamp
from railvib_ros.stream.convolution import LeadAligner, SparseBlockConvolver
from railvib_ros.stream.analysis import (
    BandSummary, BlockWindow, SiteEvent, analysis_info, overall_level, summarise_pass_by,
    summarise_site)
from railvib_ros.stream.intake import (
    BlockIntake, Counters, PendingBuffer, StreamLimits, payload_digest)

__all__ = [
    "BandSummary", "BlockAssembler", "BlockIntake", "BlockWindow", "Counters",
    "CreditWindow", "LeadAligner", "MalformedBlock", "PassByInfo", "PendingBuffer",
    "SeqStatus", "SequenceTracker", "SimClock", "SparseBlockConvolver", "analysis_info",
    "block_size", "block_slices", "check_block", "from_stamp", "n_blocks", "overall_level",
    "pass_seed", "SiteEvent", "summarise_pass_by", "summarise_site", "to_stamp",
    "StreamLimits", "payload_digest",
]
