"""OrientNet, its covariance parameterisation and the manifold NLL."""
from __future__ import annotations

import math

import pytest
import torch

from idol_lightning.geometry import boxplus, normalize
from idol_lightning.losses import manifold_nll
from idol_lightning.models.covariance import covariance_cholesky, covariance_from_cholesky
from idol_lightning.models.orientnet import OrientNet


@pytest.mark.parametrize("kind", ["partial_correlation", "cholesky"])
def test_covariance_is_positive_definite_for_any_output(kind):
    raw = torch.randn(5000, 6, dtype=torch.float64) * 3.0
    sigma = covariance_from_cholesky(covariance_cholesky(raw, kind))
    eig = torch.linalg.eigvalsh(sigma)
    assert (eig > 0).all()
    assert torch.allclose(sigma, sigma.transpose(-1, -2))


def test_partial_correlation_keeps_paper_sigmas_and_first_correlations():
    raw = torch.tensor([[math.log(0.1), math.log(0.2), math.log(0.3), 0.5, -0.3, 0.8]])
    sigma = covariance_from_cholesky(covariance_cholesky(raw))[0]
    std = sigma.diagonal().sqrt()
    assert torch.allclose(std, torch.tensor([0.1, 0.2, 0.3]), atol=1e-6)
    corr = sigma / (std[:, None] * std[None, :])
    assert torch.isclose(corr[0, 1], 0.999 * torch.tanh(torch.tensor(0.5)), atol=1e-6)
    assert torch.isclose(corr[0, 2], 0.999 * torch.tanh(torch.tensor(-0.3)), atol=1e-6)


def test_paper_style_bounded_correlations_can_fail_but_ours_cannot():
    rho = 0.9  # ρ12 = ρ13 = 0.9, ρ23 = -0.9 is not a correlation matrix
    naive = torch.tensor([[1, rho, rho], [rho, 1, -rho], [rho, -rho, 1]])
    assert torch.linalg.eigvalsh(naive).min() < 0
    raw = torch.tensor([[0.0, 0.0, 0.0, math.atanh(rho), math.atanh(rho), -math.atanh(rho)]])
    assert torch.linalg.eigvalsh(covariance_from_cholesky(covariance_cholesky(raw))).min() > 0


def test_nll_matches_gaussian_density():
    q_pred = normalize(torch.randn(4, 4, dtype=torch.float64))
    delta = torch.randn(4, 3, dtype=torch.float64) * 0.1
    q_true = boxplus(q_pred, delta)
    chol = covariance_cholesky(torch.randn(4, 6, dtype=torch.float64))
    sigma = covariance_from_cholesky(chol)
    dist = torch.distributions.MultivariateNormal(torch.zeros(3, dtype=torch.float64), covariance_matrix=sigma)
    expected = -dist.log_prob(delta).mean()
    assert torch.isclose(manifold_nll(q_true, q_pred, chol), expected, atol=1e-9)


def test_nll_mask_ignores_steps():
    q = normalize(torch.randn(1, 6, 4))
    chol = covariance_cholesky(torch.zeros(1, 6, 6))
    bad = q.clone()
    bad[0, 3:] = normalize(torch.randn(3, 4))
    mask = torch.tensor([[True, True, True, False, False, False]])
    assert torch.isclose(manifold_nll(bad, q, chol, mask), manifold_nll(q[:, :3], q[:, :3], chol[:, :3]))


def test_orientnet_shapes_unit_quaternions_and_state_carry():
    torch.manual_seed(0)
    net = OrientNet()
    x = torch.randn(2, 50, 9)
    q, chol, _ = net(x)
    assert q.shape == (2, 50, 4) and chol.shape == (2, 50, 3, 3)
    assert torch.allclose(q.norm(dim=-1), torch.ones(2, 50), atol=1e-5)
    q1, _, state = net(x[:, :20])
    q2, _, _ = net(x[:, 20:], state)
    assert torch.allclose(torch.cat([q1, q2], 1), q, atol=1e-5)


def test_orientnet_learns_a_fixed_orientation():
    torch.manual_seed(0)
    net = OrientNet(hidden_size=16, head_width=16)
    target = normalize(torch.tensor([0.5, 0.5, -0.5, 0.5])).expand(8, 20, 4)
    x = torch.randn(8, 20, 9)
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    first = None
    for _ in range(150):
        q, chol, _ = net(x)
        loss = manifold_nll(target, q, chol)
        first = first if first is not None else loss.item()
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < first - 3.0
