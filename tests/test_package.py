# SPDX-License-Identifier: Apache-2.0
"""The package's structure and its Python API: layers without import cycles, one name per
concept, tbmhil.simulate, tbm-hil --version."""

from __future__ import annotations

import ast
import json
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

import tbmhil
from conftest import REPO_ROOT, CliRun
from tbmhil.control import native
from tbmhil.output.trace import read_csv, summarize
from tbmhil.simulation.loop import SimConfig, run_sim

SRC = REPO_ROOT / "hil" / "src"
PACKAGE = SRC / "tbmhil"

# The layers, lowest first (tbmhil/__init__.py's docstring): a module may import its own layer
# and the ones before it. The root's private helpers (_version, _resources) are leaves below all.
LAYERS = ("tbmhil._version", "tbmhil._schema", "tbmhil._resources", "tbmhil._signals", "tbmhil.params", "tbmhil.output",
          "tbmhil.control", "tbmhil.simulation", "tbmhil.bus", "tbmhil.cli", "tbmhil")


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PACKAGE.rglob("*.py")):
        parts = list(p.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = p
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The package modules `name` imports anywhere in its file (module level, in functions, under
    TYPE_CHECKING), each `from X import y` counted as X.y when that is a module, else as X."""
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.split(".")[0] == "tbmhil")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parent = base[: len(base) - node.level + 1]
                target = ".".join(parent + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "tbmhil":
                continue
            subs = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in modules]
            out.update(subs if subs else [target])
    return {m for m in out if m in modules and m != name}


def _layer(module: str) -> int:
    best = -1
    for i, prefix in enumerate(LAYERS):
        if module == prefix or module.startswith(prefix + "."):
            if best < 0 or len(prefix) > len(LAYERS[best]):
                best = i
    assert best >= 0, module
    return best


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {m: _imports(m, p, modules) for m, p in modules.items()}


def test_the_import_graph_has_no_cycle() -> None:
    graph = _graph()
    assert len(graph) > 25 and "tbmhil.bus.harness" in graph["tbmhil.cli.run"]
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                cycle = stack[stack.index(d):] + [d]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_each_layer_imports_only_the_layers_below() -> None:
    bad = [f"{m} ({LAYERS[_layer(m)]}) imports {d} ({LAYERS[_layer(d)]})"
           for m, deps in _graph().items() for d in sorted(deps) if _layer(d) > _layer(m)]
    assert not bad, "\n".join(bad)


def test_one_cli_module_per_command() -> None:
    parser = __import__("tbmhil.cli", fromlist=["build_parser"]).build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    commands = set(sub.choices)
    assert commands == {"sim", "run", "demo", "figures"}
    for c in commands:
        assert (PACKAGE / "cli" / f"{c}.py").is_file(), c


def _defined_names() -> dict[str, list[str]]:
    """Top-level classes, functions and assignments of every module: name -> modules."""
    out: dict[str, list[str]] = {}
    for m, p in _modules().items():
        for node in ast.parse(p.read_text(encoding="utf-8")).body:
            names: list[str] = []
            if isinstance(node, (ast.ClassDef, ast.FunctionDef)):
                names = [node.name]
            elif isinstance(node, ast.Assign):
                names = [t.id for t in node.targets if isinstance(t, ast.Name)]
            for n in names:
                out.setdefault(n, []).append(m)
    return out


def test_one_name_per_concept() -> None:
    """The names the glossary retired are gone; `Controller` is only the loop's protocol."""
    names = _defined_names()
    for retired in ("MODES", "MAX_ITERATIONS", "max_iterations"):
        assert retired not in names, (retired, names.get(retired))
    assert names["Controller"] == ["tbmhil.simulation.loop"]
    assert names["COORDINATIONS"] == ["tbmhil.control.native"]
    assert names["TIMINGS"] == ["tbmhil.bus.harness"]
    from tbmhil.bus.harness import TIMINGS, BusConfig
    assert TIMINGS == ("lockstep", "realtime") and BusConfig().timing == "lockstep"
    assert native.COORDINATIONS == ("sequential", "parallel", "decentralized", "centralized")


def test_simulate_is_tbm_hil_sim(cli: CliRun, tmp_path: Path) -> None:
    """tbmhil.simulate runs exactly what `tbm-hil sim` runs, with the same options."""
    r = tbmhil.simulate("step", motors=4, agents=2, coordination="parallel", iterations=2, duration_s=1.0, seed=3)
    assert isinstance(r, tbmhil.Result)
    assert r.config == SimConfig(scenario="step", coordination="parallel", iterations=2, duration_s=1.0, seed=3)
    assert r.trace.steps == 100 and r.trace.n_motors == 4
    assert r.summary["coordination"] == "parallel" and r.summary["iterations"] == 2
    assert r.summary["steps"] == 100 and r.summary["constraint_violations"] == 0
    direct = run_sim(SimConfig(scenario="step", coordination="parallel", iterations=2, duration_s=1.0, seed=3))
    np.testing.assert_array_equal(r.trace.torque_set, direct.torque_set)
    out = cli("sim", "--scenario", "step", "--coordination", "parallel", "--iterations", "2", "--duration", "1",
              "--seed", "3", "--quiet", "--csv", str(tmp_path / "cli.csv"), "--summary", str(tmp_path / "cli.json"))
    assert out.returncode == 0, out.stderr
    limits = (r.trace.i_m, r.trace.torque_min_Nm, r.trace.torque_max_Nm)
    from_cli = read_csv(tmp_path / "cli.csv", *limits)
    np.testing.assert_array_equal(from_cli.torque_set, r.trace.torque_set)
    cli_summary = json.loads((tmp_path / "cli.json").read_text())
    for k in ("rmse_omega_m", "torque_spread_max", "mean_iterations_used", "omega_m_final"):
        assert cli_summary[k] == r.summary[k], k
    # the writers of the Result
    csv_path = r.write_csv(tmp_path / "api.csv")
    np.testing.assert_array_equal(read_csv(csv_path, *limits).omega_m, r.trace.omega_m)
    rrd = r.write_rrd(tmp_path / "api.rrd")
    assert rrd.stat().st_size > 1000


def test_simulate_rejects_bad_options_before_running() -> None:
    with pytest.raises(ValueError, match="unknown coordination"):
        tbmhil.simulate(coordination="round-robin")
    with pytest.raises(ValueError, match="use --iterations"):
        tbmhil.simulate(controller={"max_iterations": 5})
    with pytest.raises(ValueError, match="unknown scenario"):
        tbmhil.simulate("set9")


def test_simulate_double_and_summary_match_summarize() -> None:
    r = tbmhil.simulate("step", duration_s=0.5, double=True)
    assert r.summary == summarize(r.trace)
    assert r.trace.meta["precision"] == "double"


def test_version(cli: CliRun) -> None:
    """One version: tbmhil.__version__ is the installed distribution's; --version adds the C library's."""
    assert tbmhil.__version__ == metadata.version("tbmhil")
    r = cli("--version")
    assert r.returncode == 0, r.stderr
    lib = native.load()
    lines = r.stdout.splitlines()
    assert lines[0] == f"tbm-hil {tbmhil.__version__}"
    assert lines[1].startswith(f"C library: version {lib.limits['version']} (float), ")
    assert lines[1].endswith(str(lib.path))


def test_py_typed_is_shipped() -> None:
    assert (PACKAGE / "py.typed").is_file()
