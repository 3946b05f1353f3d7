"""Fuzz the parameter server with generated requests and count what happened to them.

    .venv/bin/python bench/bench_fuzz_params.py [--n 100000] [--seed 1]

The server holds the target's parameters (`brahma.hil.target_params.param_specs(12)`: K 12x36,
reference.*, output.enable) plus an int and a float without range. Each input is one
`ParamServer.request(name, value)`: a known name (90 %) or a random one, and a value drawn from
floats (NaN, +-Inf, huge, subnormal, -0.0), ints (also beyond int64), bools, strings, None,
bytes, dicts, nested and ragged lists, and numpy arrays of many dtypes and shapes (the right
shape a third of the time). Pending changes are applied every 100 requests.

Outcomes: accepted; refused with ParameterError (by what its message says) or another
ConfigError; "unhandled": any other exception. An accepted value is checked once applied
(shape, kind, finite, in range, equal to what was sent): "accepted, not as sent" counts
values the server changed silently. Exit status 1 if unhandled > 0.
"""

from __future__ import annotations

import argparse
import math
import random
import re
import sys
import time
import warnings
from collections import Counter
from typing import Any

import numpy as np

from brahma.errors import ConfigError
from brahma.hil.target_params import param_specs
from brahma.rt.params import ParameterError, ParamServer, ParamSpec

REASONS = [  # (label, pattern in the ParameterError message), first match wins
    ("unknown name", r"no parameter named"),
    ("wrong shape", r"got shape"),
    ("wrong dtype", r"got dtype"),
    ("str for a number", r"got str"),
    ("not finite", r"not finite"),
    ("out of range", r"outside the range"),
    ("ragged / non-numeric", r"ragged or non-numeric|cannot be read as an array"),
    ("not a valid choice", r"not a valid choice"),
    ("not a str (enum)", r"got \w+"),
]
DTYPES = [np.float64, np.float32, np.float16, np.int64, np.int32, np.int8, np.uint64,
          np.uint8, np.bool_, np.complex128, np.str_, object, "datetime64[s]"]


def make_server() -> tuple[ParamServer, dict[str, ParamSpec]]:
    specs = dict(param_specs(12))
    specs["count"] = ParamSpec("int", doc="an int without range")
    specs["gain"] = ParamSpec("float", doc="a float without range")
    server = ParamServer()
    initial = {"K": np.zeros((12, 36)), "reference.kind": "step",
               "reference.amplitude": np.zeros(12), "reference.t0": 0.5,
               "reference.period": 2.0, "reference.duty": 0.5, "reference.omega": 5.0,
               "output.enable": True, "count": 0, "gain": 0.0}
    for name, spec in specs.items():
        server.declare(name, spec, initial[name])
    return server, specs


def scalar(rng: random.Random) -> Any:
    pick = rng.randrange(14)
    if pick == 0:
        return rng.choice([math.nan, math.inf, -math.inf])
    if pick == 1:
        return rng.choice([1e308, -1e308, 5e-324, -0.0, 1e300 * 10])
    if pick == 2:
        return rng.uniform(-10, 10)
    if pick == 3:
        return rng.randint(-10, 10)
    if pick == 4:
        return rng.choice([2**63, -(2**63) - 1, 2**64, 10**400, 2**63 - 1])
    if pick == 5:
        return rng.random() < 0.5
    if pick == 6:
        return rng.choice(["step", "pulse", "sine", "zero", "Step", "", "nan", "1.0", "é"])
    if pick == 7:
        return None
    if pick == 8:
        return bytes(rng.randrange(256) for _ in range(rng.randrange(4)))
    if pick == 9:
        return {"a": 1}
    if pick == 10:
        return complex(rng.uniform(-1, 1), 1)
    if pick == 11:
        return np.float32(rng.uniform(-5, 5))
    if pick == 12:
        return np.uint64(rng.choice([0, 7, 2**64 - 1]))
    return rng.uniform(1e-3, 1.0)


def nested(rng: random.Random, depth: int = 0) -> Any:
    if depth > 2 or rng.random() < 0.3:
        return scalar(rng)
    return [nested(rng, depth + 1) for _ in range(rng.randrange(5))]


def array(rng: random.Random, shape: tuple[int, ...]) -> np.ndarray:
    dt = rng.choice(DTYPES)
    data = np.array([rng.uniform(-20, 20) for _ in range(math.prod(shape))]).reshape(shape)
    if rng.random() < 0.1:
        data.flat[rng.randrange(max(1, data.size))] = rng.choice([np.nan, np.inf]) if \
            data.size else 0
    try:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # NaN cast to int, on purpose
            return data.astype(dt)
    except (TypeError, ValueError):
        return data.astype(object)


def value_for(rng: random.Random, spec: ParamSpec | None) -> Any:
    pick = rng.randrange(3)
    if pick == 0:
        return scalar(rng)
    if pick == 1:
        return nested(rng)
    shape = spec.shape if spec is not None and rng.random() < 0.5 else rng.choice(
        [(), (1,), (12,), (12, 36), (36, 12), (2, 3, 4)])
    return array(rng, shape)


def conforms(spec: ParamSpec, sent: Any, stored: Any) -> bool:
    if spec.kind == "enum":
        return stored == sent and stored in spec.choices
    a = np.asarray(stored)
    kind = {"float": "f", "int": "i", "bool": "b"}[spec.kind]
    if a.shape != spec.shape or a.dtype.kind != kind:
        return False
    if spec.kind == "float" and spec.finite and not np.all(np.isfinite(a)):
        return False
    if spec.range is not None and not np.all((a >= spec.range[0]) & (a <= spec.range[1])):
        return False
    s = np.asarray(sent)
    if s.dtype.kind in "iu" and a.dtype.kind == "i":
        return bool(np.all(s.astype(object) == a.astype(object)))  # exact, no wrap
    with np.errstate(all="ignore"):
        return bool(np.array_equal(a, s.astype(a.dtype), equal_nan=True))


def classify(text: str) -> str:
    for label, pattern in REASONS:
        if re.search(pattern, text):
            return label
    return "other reason"


def run(n: int, seed: int) -> tuple[Counter, Counter, list[str], float]:
    rng = random.Random(seed)
    server, specs = make_server()
    names = list(specs)
    outcomes: Counter = Counter()
    refused: Counter = Counter()
    examples: list[str] = []
    pending: list[tuple[str, Any]] = []
    t0 = time.perf_counter()
    for i in range(n):
        if rng.random() < 0.9:
            name = rng.choice(names)
        else:
            name = rng.choice(["", "k", "K ", "reference", "ref.kind", "é", "K.x", "\x00"])
        value = value_for(rng, specs.get(name))
        try:
            with np.errstate(all="ignore"):
                server.request(name, value)
        except ParameterError as e:
            outcomes["refused: ParameterError"] += 1
            refused[classify(str(e))] += 1
        except ConfigError as e:
            outcomes["refused: other ConfigError"] += 1
            refused[f"ConfigError {type(e).__name__}"] += 1
        except Exception as e:  # what the server must never do
            outcomes["unhandled"] += 1
            if len(examples) < 5:
                examples.append(f"{type(e).__name__}: {e} ({name!r} = {value!r:.80})")
        else:
            outcomes["accepted"] += 1
            pending = [(k, v) for k, v in pending if k != name] + [(name, value)]
        if i % 100 == 99 or i == n - 1:
            server.apply_pending(i)
            for k, v in pending:
                if not conforms(specs[k], v, server.get(k)):
                    outcomes["accepted, not as sent"] += 1
                    refused[f"(changed silently: {k})"] += 1
                    if len(examples) < 6:
                        examples.append(f"changed silently: {k!r} = {v!r:.60} -> "
                                        f"{server.get(k)!r:.60}")
            pending = []
    return outcomes, refused, examples, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    outcomes, refused, examples, took = run(args.n, args.seed)
    print(f"ParamServer.request fuzz: {args.n} inputs, seed {args.seed}, {took:.1f} s "
          f"({args.n / took:,.0f} requests/s)\n")
    print(f"{'outcome':<32}{'count':>10}")
    for key in ("accepted", "accepted, not as sent", "refused: ParameterError",
                "refused: other ConfigError", "unhandled"):
        print(f"{key:<32}{outcomes[key]:>10}")
    print(f"\n{'ParameterError by reason':<32}{'count':>10}  (and accepted values changed)")
    for key, count in refused.most_common():
        print(f"{key:<32}{count:>10}")
    if examples:
        print("\nexamples:")
        for e in examples:
            print(f"  {e}")
    return 1 if outcomes["unhandled"] else 0


if __name__ == "__main__":
    sys.exit(main())
