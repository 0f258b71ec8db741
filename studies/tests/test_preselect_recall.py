"""studies/preselect_recall.py: where the mode closest to the ground truth ranks, and survives."""
from __future__ import annotations

import numpy as np
import pytest

from studies import preselect_recall


@pytest.fixture(scope="module")
def preselect_run(tmp_path_factory):
    """The smoke preset with a cheap scorer keeping 6 of its 10 modes."""
    from gcf_train.config import load_config
    from gcf_train.train import train

    out = tmp_path_factory.mktemp("preselect-run")
    train(load_config("smoke", ["model.preselect=6"]), out, show_progress=False)
    return out


def _validation(ckpt, n: int = 200):
    from gcf_rt.scene import normalize
    from gcf_train.data.sources import load_split

    val = load_split(ckpt.config.data, ckpt.spec, "val")
    return normalize(val.take(np.arange(min(n, len(val)))))


@pytest.mark.parametrize("run", ["smoke_run", "preselect_run"])
def test_the_top_k_share_is_that_of_the_decoded_modes(run, request):
    """A closest mode ranked under top-k is exactly one that `predict` decodes."""
    import torch

    from gcf_train.checkpoint import load_checkpoint
    from gcf_train.losses.soft_label import mode_distances

    ckpt = load_checkpoint(request.getfixturevalue(run) / "best.pt")
    model, k = ckpt.model.eval(), ckpt.config.model.top_k
    scenes = _validation(ckpt)
    rank, kept = preselect_recall.closest_mode_ranks(model, scenes)
    with torch.inference_mode():
        *_, decoded, _ = model.predict(*(torch.from_numpy(a) for a in (
            scenes.target_obs, scenes.neighbor_obs, scenes.neighbor_mask)), k)
        closest = mode_distances(torch.from_numpy(scenes.target_future), model.modes).argmin(-1)
    np.testing.assert_array_equal(rank < k, (decoded == closest[:, None]).any(-1).numpy())
    if ckpt.config.model.preselect:
        assert kept is not None and (kept | (rank >= k)).all()  # what is decoded was kept
    else:
        assert kept is None
