"""Any device: every tensor of training, baselines and validation is made where the run is.

No test needs a GPU. A factory call (``torch.zeros``, ``arange``, ``tensor``...) without a
``device`` on the hot path is the tensor that would stray to the CPU in a CUDA run; the test
records every such call made from the package while a run trains, refreshes its greedy
baseline and validates, and checks that every batch and parameter sits on the run's device.
"""

from __future__ import annotations

import sys
from collections import Counter

import pytest
import torch
from torch.overrides import TorchFunctionMode

from hybridnet_rl.device import resolve_device
from hybridnet_rl.envs import RunSettings
from hybridnet_rl.problem.generator import get_generator
from hybridnet_rl.trainers import Validator
from tests.test_trainer import TINY_TASKS, tiny_trainer

FACTORIES = {
    torch.zeros,
    torch.ones,
    torch.full,
    torch.empty,
    torch.arange,
    torch.tensor,
    torch.as_tensor,
    torch.rand,
    torch.randn,
    torch.randint,
    torch.randperm,
    torch.eye,
    torch.linspace,
    torch.scalar_tensor,
}
#: Build problems from Python specs on the CPU, then move them once (``.to(device)``).
BUILT_ON_CPU = (
    "hybridnet_rl/problem/spec.py",
    "hybridnet_rl/problem/generator.py",
    "hybridnet_rl/problem/io.py",
)


class DevicelessFactories(TorchFunctionMode):
    """Counts factory calls without ``device=`` made directly from ``hybridnet_rl``."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: Counter[str] = Counter()

    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        if func in FACTORIES and "device" not in kwargs:
            caller = sys._getframe(1).f_code.co_filename
            where = caller.rsplit("hybridnet_rl/", 1)
            if (
                len(where) == 2
                and "site-packages" not in caller
                and not caller.endswith(BUILT_ON_CPU)
            ):
                self.calls[f"{where[1]}:{sys._getframe(1).f_lineno} {func.__name__}"] += 1
        return func(*args, **kwargs)


@pytest.mark.parametrize(
    "baseline, settings",
    [
        ("greedy_rollout", {}),
        ("batch_mean", {"stochastic": True, "estimator_noise": True}),
        ("none", {"semantics": "reference"}),
    ],
)
def test_no_tensor_strays_from_the_run_device(tmp_path, baseline, settings):
    problems = get_generator("small", num_tasks=TINY_TASKS, seed=7)(3)
    validator = Validator(problems, RunSettings(rounds=2, **settings), samples=2, optimum=False)
    trainer = tiny_trainer(
        tmp_path,
        steps=2,
        baseline=baseline,
        validator=validator,
        device="cpu",
        env_options=settings,
    )
    devices = set()

    def where(batch):
        devices.update(t.device for t in batch.values(True, True))
        return batch

    trainer.register_op("batch_process", where)
    mode = DevicelessFactories()
    with mode:
        trainer.fit()
    assert not mode.calls, f"factory calls without a device: {dict(mode.calls)}"
    assert devices == {trainer.device} == {p.device for p in trainer.policy.parameters()}


def test_the_check_catches_a_deviceless_factory():
    mode = DevicelessFactories()
    with mode:
        exec(compile("torch.zeros(3)", "hybridnet_rl/fake.py", "exec"), {"torch": torch})
    assert list(mode.calls) == ["fake.py:1 zeros"]


@pytest.mark.parametrize("name", ["gpu", "cuda:x", 3.5])
def test_bad_device_names_are_refused(name):
    with pytest.raises(ValueError, match="not a torch device"):
        resolve_device(name)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_missing_cuda_is_an_input_error(tmp_path, capsys):
    from hybridnet_rl.cli import main

    with pytest.raises(ValueError, match="no CUDA device"):
        resolve_device("cuda")
    assert main(["train", "experiment=ci", "trainer.device=cuda", f"out_dir={tmp_path}"]) == 2
    solve = ["solve", "--method", "hybridnet", "--generate", "small:2"]
    assert main([*solve, "--out", str(tmp_path / "r.json"), "--device", "cuda"]) == 2
    err = capsys.readouterr().err
    assert "trainer.device: device 'cuda': no CUDA device" in err
    assert "--device: device 'cuda': no CUDA device" in err and "Traceback" not in err
