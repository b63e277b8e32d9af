"""Block convolution of the streamed forces, and re-blocking of its late output."""

import numpy as np

from railvib_ros.stream.blocks import block_size, n_blocks


class SparseBlockConvolver:
    """Causal block convolution v[n] = Σ_i Σ_m h[m, i] F_i[n − m] for sparse force blocks.

    Same result as :class:`railvib_ros.chain.coupling.BlockConvolver` (and so as
    :func:`railvib_ros.chain.coupling.convolve` of the whole record), made fast enough for the
    live stream: the responses are transformed once for one FFT size (blocks of up to
    ``block_length`` samples), stored per sleeper, and a block only touches the sleepers
    whose force in it is not all zero. On the unwrapped track only the ``n_bays`` sleepers
    around the train carry force at any instant, a fifth of them for the paper's case.

    Parameters
    ----------
    h : (n_taps, n_s, n_rec) m/(s·N) per sample
        From :func:`railvib_ros.chain.coupling.impulse_responses`.
    block_length : int
        Largest block that :meth:`process` will be given, samples.
    """

    def __init__(self, h, block_length):
        """Transform ``h`` for blocks of up to ``block_length`` samples."""
        from scipy import fft as sfft
        self._fft = sfft
        h = np.asarray(h, dtype=float)
        if h.ndim != 3:
            raise ValueError(f"h must have shape (n_taps, n_s, n_rec), got {h.shape}")
        self.block_length = int(block_length)
        if self.block_length < 1:
            raise ValueError(f"block_length = {block_length} must be >= 1")
        self.n_taps, self.n_sleepers, self.n_receivers = h.shape
        self.n_fft = sfft.next_fast_len(self.block_length + self.n_taps - 1, real=True)
        # (n_f, n_s, n_rec): per frequency, the sleepers of a block are one contiguous
        # (n_active, n_rec) matrix, so the sum over sleepers is one batched product
        self._H = sfft.rfft(h, n=self.n_fft, axis=0)
        self.reset()

    def twin(self):
        """Return a second convolver of the same responses (shared), in zero state."""
        import copy
        other = copy.copy(self)
        other.reset()
        return other

    def reset(self):
        """Forget the past: the next block starts from zero state."""
        self._tail = np.zeros((self.n_taps - 1, self.n_receivers))

    def process(self, block):
        """Convolve the next ``n_b`` samples (n_b, n_s) N; return (n_b, n_rec) m/s."""
        block = np.asarray(block, dtype=float)
        if block.ndim != 2 or block.shape[1] != self.n_sleepers:
            raise ValueError(f"block must have shape (n_b, {self.n_sleepers}), "
                             f"got {block.shape}")
        n_b = block.shape[0]
        if n_b > self.block_length:
            raise ValueError(f"block of {n_b} samples exceeds block_length = "
                             f"{self.block_length}")
        n_y = n_b + self.n_taps - 1
        active = np.flatnonzero(np.any(block != 0.0, axis=0))
        if active.size:
            # the loaded sleepers surround the train: one span, the zero columns inside it
            # add nothing
            lo, hi = int(active[0]), int(active[-1]) + 1
            F = self._fft.rfft(block[:, lo:hi], n=self.n_fft, axis=0)    # (n_f, n_a)
            V = np.matmul(F[:, None, :], self._H[:, lo:hi, :])[:, 0, :]   # (n_f, n_rec)
            y = self._fft.irfft(V, n=self.n_fft, axis=0)[:n_y]
        else:
            y = np.zeros((n_y, self.n_receivers))
        y[:self.n_taps - 1] += self._tail
        self._tail = y[n_b:].copy()
        return y[:n_b]

    def process_pair(self, block, twin, twin_block):
        """Convolve ``block`` here and ``twin_block`` in ``twin`` in one pass over the responses.

        ``twin`` is a :meth:`twin` of this convolver (the same responses, its own state);
        the result equals ``(self.process(block), twin.process(twin_block))`` to rounding.
        The two blocks (e.g. a force block and the same block windowed) share one read of
        the transformed responses, which dominates the cost: the pair costs about what
        one block does (48 channels, 60 loaded sleepers: 68 ms against 2 × 67 ms).

        Returns
        -------
        y, y_twin : (n_b, n_rec) each
        """
        if twin._H is not self._H:
            raise ValueError("twin must be a twin() of this convolver (shared responses)")
        a = np.asarray(block, dtype=float)
        b = np.asarray(twin_block, dtype=float)
        if a.shape != b.shape:
            raise ValueError(f"block {a.shape} and twin_block {b.shape} must have one shape")
        if a.ndim != 2 or a.shape[1] != self.n_sleepers or a.shape[0] > self.block_length:
            return self.process(a), twin.process(b)          # raises the usual error
        active = np.flatnonzero(np.any(a != 0.0, axis=0) | np.any(b != 0.0, axis=0))
        if active.size == 0:
            return self.process(a), twin.process(b)
        n_b = a.shape[0]
        n_y = n_b + self.n_taps - 1
        lo, hi = int(active[0]), int(active[-1]) + 1
        F = self._fft.rfft(np.stack([a[:, lo:hi], b[:, lo:hi]], axis=1), n=self.n_fft,
                           axis=0)                                    # (n_f, 2, n_a)
        V = np.matmul(F, self._H[:, lo:hi, :])                        # (n_f, 2, n_rec)
        y = self._fft.irfft(V, n=self.n_fft, axis=0)[:n_y]            # (n_y, 2, n_rec)
        out = []
        for conv, yk in ((self, y[:, 0, :]), (twin, y[:, 1, :])):
            yk = np.array(yk)
            yk[:conv.n_taps - 1] += conv._tail
            conv._tail = yk[n_b:].copy()
            out.append(yk[:n_b])
        return out[0], out[1]


class LeadAligner:
    """Re-blocks a streamed convolution output that runs ``lead`` samples late.

    Impulse responses stored with ``lead`` samples before t = 0 (the acausal part of a
    hysteretically damped response, :func:`railvib_ros.chain.coupling.impulse_responses`) make a
    causal block convolver emit sample n of the velocity only with input sample
    n + ``lead``. Pushing the convolver output here drops the first ``lead`` samples and
    hands back the velocity in the blocks of the input (same numbering, same sizes), so
    the stream equals :func:`railvib_ros.chain.coupling.convolve` with that ``lead``. After the
    last input block, feed ``remaining`` zero samples through the convolver to get the
    rest.

    Parameters
    ----------
    lead : int
        Samples the output runs late.
    n_samples : int
        Samples of the record (of the pass-by).
    block_length : int
        Samples per block (the last one may be shorter).
    n_channels : int
        Output channels (receivers).
    """

    def __init__(self, lead, n_samples, block_length, n_channels):
        """Start a record; nothing pushed yet."""
        if int(lead) < 0:
            raise ValueError(f"lead = {lead} must be >= 0")
        self.lead = int(lead)
        self.n_samples = int(n_samples)
        self.block_length = int(block_length)
        self._buf = np.zeros((0, int(n_channels)))
        self._pushed = 0           # convolver output samples received
        self._next = 0             # next block to hand out

    @property
    def remaining(self):
        """Return the output samples still needed to complete the record."""
        return max(0, self.n_samples + self.lead - self._pushed)

    @property
    def done(self):
        """Return True once every block has been handed out."""
        return self._next >= n_blocks(self.n_samples, self.block_length)

    def push(self, y):
        """Add convolver output (n, n_channels); return the completed ``[(sequence, block)]``."""
        y = np.asarray(y, dtype=float)
        start = self._pushed
        self._pushed += y.shape[0]
        skip = max(0, min(y.shape[0], self.lead - start))     # before t = 0
        self._buf = np.vstack([self._buf, y[skip:]])
        out = []
        while not self.done:
            size = block_size(self._next, self.n_samples, self.block_length)
            if self._buf.shape[0] < size:
                break
            out.append((self._next, self._buf[:size].copy()))
            self._buf = self._buf[size:]
            self._next += 1
        return out
