"""Row-sparse gradients for the big parameter tables (feature table ``[T, F]``, offsets ``[V, 3]``).

A training step touches a few hundred thousand of the millions of rows. Plain autograd would
allocate, zero and accumulate a dense gradient for the whole table every step, and Adam would
then update every row. Instead, :func:`gather_rows` with a :class:`RowGrad` sink adds the
gradients of the gathered rows straight into a persistent buffer and marks the rows it touched;
the optimiser (``training/optim.py``) then updates only those rows and clears them.

Without a sink, :func:`gather_rows` is plain ``table[idx]`` (the reference the tests compare to).
"""

from __future__ import annotations

import torch

from heritage_nerf.functional import native


class RowGrad:
    """Persistent gradient buffer and touched-row mask for one ``[T, C]`` parameter."""

    def __init__(self, param: torch.Tensor):
        self.grad = torch.zeros(param.shape, dtype=torch.float32, device=param.device)
        self.touched = torch.zeros(param.shape[0], dtype=torch.uint8, device=param.device)

    def rows(self) -> torch.Tensor:
        """``[M]`` int64 indices of the rows with gradient since the last :meth:`clear`."""
        return self.touched.nonzero()[:, 0]

    def clear(self, rows: torch.Tensor) -> None:
        self.grad[rows] = 0
        self.touched[rows] = 0

    def add(self, g: torch.Tensor, idx: torch.Tensor) -> None:
        """``grad[idx] += g``, marking the rows."""
        if self.grad.device.type == "cpu" and native.available():
            native.scatter_add_rows(g, idx, self.grad, self.touched)
        else:
            self.grad.index_add_(0, idx, g.to(self.grad.dtype))
            self.touched[idx] = 1


class _GatherRows(torch.autograd.Function):
    @staticmethod
    def forward(ctx, table, idx, sink):
        ctx.save_for_backward(idx)
        ctx.sink = sink
        if table.device.type == "cpu" and table.dtype == torch.float32 and native.available():
            return native.gather_rows(table.detach().contiguous(), idx)
        return table.detach().index_select(0, idx)

    @staticmethod
    def backward(ctx, g):
        (idx,) = ctx.saved_tensors
        ctx.sink.add(g, idx)
        return None, None, None


def gather_rows(table: torch.Tensor, idx: torch.Tensor, sink: RowGrad | None = None) -> torch.Tensor:
    """Rows ``table[idx]`` (``[M, C]`` for ``idx [M]``); gradients go to ``sink`` when given."""
    if sink is None or not table.requires_grad or not torch.is_grad_enabled():
        if table.device.type == "cpu" and not (table.requires_grad and torch.is_grad_enabled()) \
                and table.dtype == torch.float32 and native.available():
            return native.gather_rows(table.detach().contiguous(), idx.contiguous())
        return table.index_select(0, idx)
    return _GatherRows.apply(table, idx, sink)
