"""Start a run from a previous run's model: photos were added to a capture (capture/extend).

The new scene is in the previous scene's frame with the same box, so the previous model is a
model of the same world that lacks only what the new photos show. Training starts from the
*continuous* model as it was when the previous run froze its opacity (the opacity table, the
texture and colour branches' snapshot; capture and bake read those at the same moment), with
the previous vertex offsets and background, and runs the schedule from its first optimisation
stage:

- no carving stage: the coarse model exists to find where surfaces can be, and the previous
  model knows; the search grid is rebuilt from the previous opacity field;
- the previous carve mask is *not* kept: it was made from the previous cameras, and the new
  photos may see space they did not (the new cameras' own frustum cull applies as usual);
- per-image colour corrections start again (the images are not the same set).
"""

from __future__ import annotations

import math

import torch

from heritage_nerf.models.feature_mesh import FeatureMesh


class WarmStartError(ValueError):
    """The previous model does not fit the new run (another box, grid or model shape)."""


def same_space(a: dict, b: dict, tol: float = 1e-5) -> bool:
    """Two scene spaces' ``to_dict()`` alike (numbers to ``tol``)."""
    if set(a) != set(b):
        return False
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, (int, float)) and isinstance(y, (int, float)):
            if not math.isclose(float(x), float(y), rel_tol=tol, abs_tol=tol):
                return False
        elif isinstance(x, (list, tuple)) and isinstance(y, (list, tuple)):
            if len(x) != len(y) or not same_space(dict(enumerate(x)), dict(enumerate(y)), tol):
                return False
        elif isinstance(x, dict) and isinstance(y, dict):
            if not same_space(x, y, tol):
                return False
        elif x != y:
            return False
    return True


@torch.no_grad()
def warm_start(trainer, prev: FeatureMesh, background: torch.Tensor | None) -> None:
    """Load ``prev`` (a trained model, see :func:`training.run.load_model`) into ``trainer``'s
    model before its first step, as the module docstring says; ``background`` ``[3]`` the
    previous run's background colour (None: keep the new one's)."""
    m = trainer.model
    if not same_space(prev.space.to_dict(), m.space.to_dict()):
        raise WarmStartError("the previous model was trained in another scene box or grid than this scene's: "
                             "photos can only continue a model of the same capture (hnerf process --add-to)")
    frozen = prev.opacity_frozen
    pairs = {
        "offsets": prev.offsets,
        "table": prev.frozen_table if frozen else prev.table,
    }
    if m.fine is not None:
        if prev.fine is None:
            raise WarmStartError("the previous model has no texture encoding; this one has")
        pairs["fine"] = prev.frozen_fine if frozen and prev.frozen_fine.numel() else prev.fine
    for name, src in pairs.items():
        dst = getattr(m, name)
        if dst.shape != src.shape:
            raise WarmStartError(f"the previous model's {name} is {tuple(src.shape)}, this one's {tuple(dst.shape)}: "
                                 "train with the previous run's preset")
        dst.copy_(src.to(dst.device))
    texture = prev.snap_texture_mlp if frozen else prev.texture_mlp
    colour = prev.snap_colour_mlp if frozen else prev.colour_mlp
    try:
        m.opacity_mlp.load_state_dict(prev.opacity_mlp.state_dict())
        m.texture_mlp.load_state_dict(texture.state_dict())
        m.colour_mlp.load_state_dict(colour.state_dict())
    except RuntimeError as e:
        raise WarmStartError(f"the previous model's MLPs have another shape ({str(e)[:80]}): train with the "
                             "previous run's preset") from None
    if m.sky is not None and prev.sky is not None and m.sky.nodes == prev.sky.nodes:
        m.sky.logits.copy_(prev.sky.logits.to(m.sky.logits))  # the same cube (the same space); else it learns anew
    if background is not None and trainer.fixed_bg is None:
        trainer.bg_logit.copy_(torch.logit(background.to(trainer.bg_logit).clamp(1e-4, 1 - 1e-4)))
    # the previous model knows where surfaces are: no carving, the search grid from its field
    trainer.coarse = trainer.coarse_opts = trainer.weight_max = None
    m.occ_value.zero_()
    trainer.occupied = m.update_occupancy(trainer.cfg.occ_threshold, 0.0, generator=trainer.gen, cap_at_mean=True)
