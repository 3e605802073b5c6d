"""Adam that updates only the rows of a big table that received gradient this step.

This is the "lazy" Adam of sparse embeddings: a row's moments advance only on steps that touch
it (bias correction uses the global step, as torch's SparseAdam does). The feature table and the
vertex offsets have millions of rows of which a step touches a few percent; a dense Adam would
spend most of a CPU step streaming untouched memory.
"""

from __future__ import annotations

import torch

from heritage_nerf.functional import native
from heritage_nerf.functional.rowgrad import RowGrad


class RowSparseAdam:
    """Adam over ``(param, sink, lr)`` triples whose gradients live in :class:`RowGrad` sinks."""

    def __init__(self, groups: list[tuple[torch.nn.Parameter, RowGrad, float]],
                 betas=(0.9, 0.99), eps: float = 1e-15):
        self.groups = [{"param": p, "sink": s, "lr": lr, "base_lr": lr} for p, s, lr in groups]
        self.betas = betas
        self.eps = eps
        self.step_count = 0
        self.state = [{"m": torch.zeros_like(g["param"]), "v": torch.zeros_like(g["param"])}
                      for g in self.groups]

    @torch.no_grad()
    def step(self) -> None:
        self.step_count += 1
        b1, b2 = self.betas
        bc1 = 1 - b1 ** self.step_count
        bc2 = 1 - b2 ** self.step_count
        for g, st in zip(self.groups, self.state):
            sink: RowGrad = g["sink"]
            p = g["param"]
            if p.device.type == "cpu" and p.dtype == torch.float32 and native.available():
                native.row_adam(p.data, sink.grad, st["m"], st["v"], sink.touched, g["lr"], b1, b2,
                                bc1, bc2, self.eps, update=p.requires_grad)
                continue
            rows = sink.rows()
            if rows.numel() == 0:
                continue
            if not g["param"].requires_grad:
                sink.clear(rows)
                continue
            grad = sink.grad[rows]
            m = st["m"][rows].mul_(b1).add_(grad, alpha=1 - b1)
            v = st["v"][rows].mul_(b2).addcmul_(grad, grad, value=1 - b2)
            st["m"][rows] = m
            st["v"][rows] = v
            upd = (m / bc1) / ((v / bc2).sqrt_().add_(self.eps))
            g["param"].data[rows] -= g["lr"] * upd
            sink.clear(rows)

    def set_lr_scale(self, scale: float) -> None:
        for g in self.groups:
            g["lr"] = g["base_lr"] * scale

    def state_dict(self) -> dict:
        return {"step": self.step_count, "m": [s["m"] for s in self.state], "v": [s["v"] for s in self.state]}

    def load_state_dict(self, sd: dict) -> None:
        self.step_count = int(sd["step"])
        for st, m, v in zip(self.state, sd["m"], sd["v"]):
            st["m"].copy_(m)
            st["v"].copy_(v)
