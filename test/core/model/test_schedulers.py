"""Schedule as config: zero terminal SNR, trailing spacing, x0 recovery per prediction type."""

from __future__ import annotations

import pytest
import torch

from radarsfd_core.errors import ConfigError
from radarsfd_core.model.schedulers import make_ddim, make_ddpm, predicted_x0, snr, training_target


def test_terminal_snr_is_zero_and_first_is_large():
    s = snr(make_ddpm())
    assert s[-1] < 1e-8
    assert s[0] > 100
    assert torch.all(s[1:] <= s[:-1])  # monotone


def test_without_rescale_terminal_snr_is_not_zero():
    assert snr(make_ddpm({"rescale_betas_zero_snr": False}))[-1] > 1e-3


def test_trailing_single_step_starts_at_T():
    ddim = make_ddim()
    ddim.set_timesteps(1)
    assert ddim.timesteps.tolist() == [999]
    ddim.set_timesteps(4)
    assert ddim.timesteps.tolist()[0] == 999
    assert ddim.config.clip_sample is False


@pytest.mark.parametrize("kind", ["v_prediction", "sample"])
def test_predicted_x0_inverts_the_target(kind):
    ddpm = make_ddpm({"prediction_type": kind})
    g = torch.Generator().manual_seed(0)
    x0, eps = torch.randn(4, 4, 8, 8, generator=g), torch.randn(4, 4, 8, 8, generator=g)
    t = torch.tensor([0, 300, 700, 999])
    x_t = ddpm.add_noise(x0, eps, t)
    target = training_target(ddpm, x0, eps, t)
    torch.testing.assert_close(predicted_x0(ddpm, target, x_t, t), x0, atol=1e-4, rtol=1e-4)
    if kind == "v_prediction":
        torch.testing.assert_close(target, ddpm.get_velocity(x0, eps, t), atol=1e-5, rtol=1e-5)


def test_epsilon_with_zero_snr_is_refused_and_unknown_keys():
    with pytest.raises(ConfigError, match="cannot recover x0 at zero terminal SNR"):
        make_ddpm({"prediction_type": "epsilon"})
    assert make_ddpm({"prediction_type": "epsilon", "rescale_betas_zero_snr": False}).config.prediction_type == "epsilon"
    with pytest.raises(ConfigError, match="unknown key 'clip'"):
        make_ddim({"clip": True})
