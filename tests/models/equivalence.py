"""An encoder's fast path against its reference: the criterion of docs/encoders.md."""

import torch


def max_diff(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> dict[str, float]:
    """Per key, the largest absolute difference (in float64)."""
    return {k: float((a[k].double() - b[k].double()).abs().max()) for k in a}


def assert_same_function(
    ref: dict[str, torch.Tensor],
    ref64: dict[str, torch.Tensor],
    fast: dict[str, torch.Tensor],
    fast64: dict[str, torch.Tensor],
) -> None:
    """Outputs and gradients (dicts of tensors, the same keys) of the reference and the fast path in float32
    and float64: equal to 1e-10 in float64; in float32 the fast path is no further from the float64 values
    than the float32 reference is (2x its error + 2e-6), as two float32 implementations agree only as far
    as their summation orders do."""
    assert ref.keys() == fast.keys() == ref64.keys() == fast64.keys()
    exact = max_diff(fast64, ref64)
    assert max(exact.values()) < 1e-10, exact
    err_ref, err_fast = max_diff(ref, ref64), max_diff(fast, ref64)
    for key in err_ref:
        assert err_fast[key] <= 2 * err_ref[key] + 2e-6, (key, err_fast[key], err_ref[key])
