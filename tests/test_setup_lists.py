# SPDX-License-Identifier: Apache-2.0
"""A fresh machine has what `make test` runs: every external command of the Makefile's recipes,
tools/*.sh, .ci/run and the Python code is in tools/commands.toml with its Debian package, and
that package is in a setup list (tools/ensure_apt.sh PKG...) of each target that runs it, or in
the base system. The scanner (tools/cmdscan) is tested on small synthetic inputs first; the
table's claims about packages are checked with dpkg on this machine."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tools"))

from cmdscan import check, makefile  # noqa: E402
from cmdscan.model import Scan  # noqa: E402
from cmdscan.scan import scan_python, scan_shell  # noqa: E402
from cmdscan.table import Table  # noqa: E402


def sh(src: str) -> Scan:
    return scan_shell(textwrap.dedent(src), "t.sh")


def py(src: str) -> Scan:
    """Scans Python source. Inputs start with "# cmdscan: example" so that the repository's own
    scan (test_every_command_...) does not take them for code this file runs."""
    return scan_python(textwrap.dedent(src), "t.py")


def run(s: Scan) -> set[str]:
    """The commands run (expressions included, as their text)."""
    assert s.problems == []
    return {u.name for u in s.uses if u.kind == "run"}


def queries(s: Scan) -> set[str]:
    return {u.name for u in s.uses if u.kind == "query"}


# -- the shell scanner --------------------------------------------------------------------------------

def test_shell_lists_pipelines_and_separators() -> None:
    assert run(sh("a | b && c || d; e & f |& g\nh")) == {"a", "b", "c", "d", "e", "f", "g", "h"}


def test_shell_assignments_redirections_and_builtins_are_not_commands() -> None:
    s = sh('FOO=1 BAR="x y" qux arg >out 2>&1 <in 9>"$(lockdir)/l"; X=$(baz); echo "$X" >&2; cd /; exit 1')
    assert run(s) == {"qux", "baz", "lockdir"}


def test_shell_reserved_words_case_patterns_and_functions() -> None:
    s = sh("""
        f() { g "$@"; }
        function k { m; }
        if cond; then x; elif y; then z; else w; fi
        while ! p; do q; done
        for i in one two $(list); do r "$i"; done
        case "$1" in
            -h|--help) usage1 ;;
            pat*) u2; u3 ;;
            (paren) u4 ;;
        esac
        f; k
    """)
    assert run(s) == {"g", "m", "cond", "x", "y", "z", "w", "p", "q", "list", "r", "usage1", "u2", "u3", "u4"}


def test_shell_quotes_substitutions_and_arithmetic() -> None:
    s = sh("""
        echo 'not; a | command' "nor $(this) one" "\\$(nor_this)" \\$HOME
        v=$(a $(b) "$(c "$(d)")") w=`e` arr=(x "$(ff)" y)
        read -r x y < <(p | q) ; diff <(r1) >(r2)
        (( n & 1 )) && t1
        m=$(( 0x$(nmx | awk '{ print $1 }') + 1 ))
        [[ $x == *"$(cc)"* && -n $y ]] || t2
        ${z:-$(dflt)}
    """)
    assert run(s) == {"this", "a", "b", "c", "d", "e", "ff", "p", "q", "diff", "r1", "r2", "t1", "nmx", "awk",
                      "cc", "t2", "dflt", "${z:-$(dflt)}"}
    assert {u.name for u in s.uses if not u.static} == {"${z:-$(dflt)}"}


def test_shell_comments_continuations_and_heredocs() -> None:
    s = sh("""
        a # b; c
        long --opt \\
            --more; after
        cat <<EOF
        notacommand; neither
        EOF
        tabbed <<-'END'
        	no_cmd
        	END
        last
    """)
    assert run(s) == {"a", "long", "after", "cat", "tabbed", "last"}


def test_shell_wrappers_interpreters_and_lookups() -> None:
    s = sh("""
        timeout --kill-after=5 30 git clone x
        env -i A=1 B=2 envrun --flag
        sudo -u u sudorun; nice -n 5 nicerun; nohup nohuprun; xargs -n 1 xargsrun
        exec 9>lock; exec execrun arg
        flock 9; flock -w 3 f flockrun
        command -v looked >/dev/null || command cmdrun
        bash -c 'inner1; inner2 | inner3' ; sh -e script.sh arg
        trap 'trapped -rf "$d"' EXIT
        python3 -c 'import subprocess; subprocess.run(["pyinner"])'
        .venv/bin/python -m tbmhil.bus.vm --rwdir d -- candump -L vcan0
        python3 tools/x.py
    """)
    assert run(s) == {"timeout", "git", "env", "envrun", "sudo", "sudorun", "nice", "nicerun", "nohup", "nohuprun",
                      "xargs", "xargsrun", "execrun", "flock", "flockrun", "cmdrun", "bash", "inner1", "inner2",
                      "inner3", "sh", "trapped", "python3", "pyinner", ".venv/bin/python", "candump"}
    assert queries(s) == {"looked"}
    assert {u.name for u in s.uses if u.kind == "script"} == {"script.sh", "tools/x.py"}


def test_shell_setup_lists_and_make_calls() -> None:
    s = sh("""
        tools/ensure_apt.sh a b
        bash tools/ensure_apt.sh c
        "$root_dir/tools/ensure_apt.sh" d e
        make -k -j"$jobs" --output-sync=target test cross
        make --version; make -n all; make
    """)
    assert [x.packages for x in s.setup] == [("a", "b"), ("c",), ("d", "e")]
    assert [t for t, _ in s.make_targets] == ["test", "cross", "all"]


def test_shell_reports_what_it_cannot_parse() -> None:
    assert sh("echo 'unterminated").problems
    assert sh("x=$(unbalanced").problems
    assert sh('tools/ensure_apt.sh "$pkgs"').problems       # a package list it cannot read


def test_shell_line_numbers() -> None:
    s = sh("a\n\nb \\\n  c\n$(d)\ncat <<E\nx\nE\ne\n")
    assert {u.name: u.where for u in s.uses} == {"a": "t.sh:1", "b": "t.sh:3", "$(d)": "t.sh:5", "d": "t.sh:5",
                                                 "cat": "t.sh:6", "e": "t.sh:9"}


# -- the Python scanner --------------------------------------------------------------------------------

def test_python_subprocess_forms_and_aliases() -> None:
    s = py("""
        # cmdscan: example
        import os, shutil, subprocess
        import subprocess as sp
        from subprocess import check_output as co
        subprocess.run(["foo", "x"])
        sp.Popen(("bar",), stdout=sp.PIPE)
        co(["baz"] + ["arg"])
        subprocess.run("sa | sb", shell=True)
        os.system("sc && sd")
        os.execvp("ex", ["ex", "a"])
        shutil.which("looked")
        vm.run_in_vm(["sh", "-c", "echo x; guest"], cwd=".")
    """)
    assert run(s) == {"foo", "bar", "baz", "sa", "sb", "sc", "sd", "ex", "sh", "guest"}
    assert queries(s) == {"looked"}


def test_python_names_loops_and_expressions() -> None:
    s = py("""
        # cmdscan: example
        import shutil, subprocess, sys
        from pathlib import Path
        ROOT = Path(__file__).parent
        TOOL = ROOT / "bin" / "tool"
        def f():
            cmd = ["resolved", "-x"]
            cmd += ["more"]
            subprocess.run(cmd)
            for n in ("n1", "n2"):
                shutil.which(n)
            subprocess.run([str(TOOL), "a"])
            subprocess.run([sys.executable, "-m", "mod"])
            subprocess.Popen(argv)
    """)
    assert run(s) == {"resolved", "TOOL", "sys.executable", "argv"}
    assert queries(s) == {"n1", "n2"}
    assert {u.name for u in s.uses if not u.static} == {"TOOL", "sys.executable", "argv"}


def test_python_setup_lists_and_embedded_code() -> None:
    s = py('''
        # cmdscan: example
        import subprocess, textwrap
        from pathlib import Path
        ENSURE = Path(__file__).parent / "tools" / "ensure_apt.sh"
        PKGS = ("p1", "p2")
        subprocess.run(["bash", str(ENSURE), *PKGS])
        SCRIPT = textwrap.dedent("""\\
            import subprocess
            subprocess.Popen(["candump", "-L", "vcan0"])
        """)
    ''')
    assert [x.packages for x in s.setup] == [("p1", "p2")]
    assert run(s) == {"bash", "candump"}
    marked = py('''
        # cmdscan: example
        X = """
            # cmdscan: example
            import subprocess
            subprocess.run(["not_scanned"])
        """
    ''')
    assert run(marked) == set()


def test_python_reports_unparsable_code() -> None:
    assert py("def (:\n").problems


# -- the Makefile -----------------------------------------------------------------------------------

def _repo(tmp: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        p = tmp / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(textwrap.dedent(text).replace("        ", "\t") if rel == "Makefile" else textwrap.dedent(text))
        if text.startswith("#!"):
            p.chmod(0o755)
    return tmp


MAKEFILE = """\
TOOLCC ?= mycc
define step
$(1)/out: FORCE
        @$$(TOOLCC) -o $$@ $(1).c
endef
.PHONY: all test pytest hil demo help FORCE
test: all pytest
all: d/out
        recipetool --flag
$(eval $(call step,d))
pytest:
        tools/ensure_apt.sh pkgpy
        pytestrun
hil:
demo:
help:
        @echo help
FORCE:
"""


def test_make_dry_run_expands_variables_and_defines(tmp_path: Path) -> None:
    root = _repo(tmp_path, {"Makefile": MAKEFILE})
    db = makefile.database(root)
    assert set(db.phony) == {"all", "test", "pytest", "hil", "demo", "help", "FORCE"}
    assert db.prerequisites["test"] == ("all", "pytest")
    assert db.prerequisites["all"] == ("d/out",)
    assert run(makefile.scan_target(root, "all")) == {"recipetool", "mycc"}
    s = makefile.scan_target(root, "pytest")
    assert [x.packages for x in s.setup] == [("pkgpy",)]


def test_make_shell_functions_are_found() -> None:
    found = makefile.shell_functions("A := $(shell uname -m)\nB = x\nC := $(shell cat f | sed 's/$$a/b/')\n")
    assert found == [("uname -m", 1), ("cat f | sed 's/$a/b/'", 3)]


# -- the whole check on a synthetic repository -------------------------------------------------------

TABLE = """\
bootstrap = ["build-essential"]
[commands]
recipetool = { package = "build-essential" }
mycc = { package = "gcc", via = "build-essential" }
pytestrun = { package = "pkgpy" }
bash = { package = "bash", base = true }
make = { package = "make", via = "build-essential" }
"""


def _synthetic(tmp: Path, **extra: str) -> Path:
    files = {"Makefile": MAKEFILE, "tools/commands.toml": TABLE, "tools/ensure_apt.sh": "#!/bin/sh\n",
             ".ci/run": "#!/usr/bin/env bash\nbash tools/ensure_apt.sh build-essential\nmake test\n",
             "hil/constraints.txt": "pytest==1\n", "tests/test_x.py": "x = 1\n"}
    files.update(extra)
    return _repo(tmp, files)


def test_check_passes_on_a_consistent_repository(tmp_path: Path) -> None:
    assert check.run(_synthetic(tmp_path)).problems == []


def test_check_fails_on_an_unknown_command_in_a_test(tmp_path: Path) -> None:
    code = "# cmdscan: example\nimport subprocess\nsubprocess.run(['foo'])\n"
    root = _synthetic(tmp_path, **{"tests/test_x.py": code})
    assert any("tests/test_x.py:3: command 'foo' is not in tools/commands.toml" in p
               for p in check.run(root).problems)


def test_check_fails_on_an_unknown_command_in_a_recipe(tmp_path: Path) -> None:
    root = _synthetic(tmp_path, Makefile=MAKEFILE.replace("        recipetool --flag\n",
                                                          "        recipetool --flag\n        @foo x\n"))
    assert any("command 'foo' is not in" in p for p in check.run(root).problems)


def test_check_fails_when_no_setup_list_of_the_target_has_the_package(tmp_path: Path) -> None:
    table = TABLE + 'foo = { package = "pkgfoo" }\n'
    code = "# cmdscan: example\nimport subprocess\nsubprocess.run(['foo'])\n"
    root = _synthetic(tmp_path, **{"tools/commands.toml": table, "tests/test_x.py": code})
    probs = check.run(root).problems
    assert any("tests/test_x.py:3: foo needs the Debian package pkgfoo, which no setup list that `make pytest`"
               in p for p in probs), probs
    # installed by pytest's setup list but not by hil's or demo's (which also run the Python code)
    mk = MAKEFILE.replace("tools/ensure_apt.sh pkgpy", "tools/ensure_apt.sh pkgpy pkgfoo")
    probs = check.run(_synthetic(tmp_path, Makefile=mk, **{"tools/commands.toml": table,
                                                            "tests/test_x.py": code})).problems
    assert not any("`make pytest`" in p for p in probs) and any("`make hil`" in p for p in probs), probs


def test_check_optional_commands_must_be_looked_up(tmp_path: Path) -> None:
    table = TABLE + 'opt = { package = "pkgopt", optional = "falls back" }\n'
    unguarded = "#!/bin/sh\nopt --version\n"
    root = _synthetic(tmp_path, **{"tools/commands.toml": table, "tools/a.sh": unguarded})
    assert any("opt is optional" in p for p in check.run(root).problems)
    guarded = "#!/bin/sh\nif command -v opt >/dev/null; then opt --version; fi\n"
    root = _synthetic(tmp_path, **{"tools/commands.toml": table, "tools/a.sh": guarded})
    assert check.run(root).problems == []


def test_check_fails_on_unused_entries_and_unknown_expressions(tmp_path: Path) -> None:
    table = TABLE + 'stale = { package = "x" }\n'
    code = "# cmdscan: example\nimport subprocess\nsubprocess.run([TOOL])\n"
    probs = check.run(_synthetic(tmp_path, **{"tools/commands.toml": table, "tests/test_x.py": code})).problems
    assert any("commands.stale is used nowhere" in p for p in probs)
    assert any("the program 'TOOL' is an expression" in p for p in probs)


def test_check_follows_scripts_and_python_setup_lists(tmp_path: Path) -> None:
    mk = MAKEFILE.replace("        recipetool --flag\n", "        recipetool --flag\n        tools/helper.sh\n")
    table = TABLE + 'inner = { package = "pkginner" }\n'
    root = _synthetic(tmp_path, Makefile=mk, **{"tools/commands.toml": table,
                                                "tools/helper.sh": "#!/bin/sh\ninner\n"})
    assert any("inner needs the Debian package pkginner, which no setup list that `make all`" in p
               for p in check.run(root).problems)
    code = "# cmdscan: example\nimport subprocess\nsubprocess.run(['bash', 'tools/ensure_apt.sh', 'pkgvm'])\n"
    root = _synthetic(tmp_path, **{"tests/test_x.py": code, "tools/helper.sh": "#!/bin/sh\n"})
    assert any("installs pkgvm, which `make pytest` does not install first" in p for p in check.run(root).problems)


# -- the repository -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def report() -> check.Report:
    return check.run(REPO)


def test_every_command_of_the_repository_is_installed_by_its_targets(report: check.Report) -> None:
    assert report.problems == []
    # what the issue found: candump (can-utils) in the VM test, and the VM's own needs
    assert "can-utils" in report.contexts["pytest"] and "can-utils" in report.contexts["hil"]
    assert {"tests/test_vm.py"} <= {w.rsplit(":", 1)[0] for w in report.rows["candump"].wheres}
    assert report.rows["file"].contexts >= {"pytest", "hil", "demo"}


def test_vm_packages_are_the_vm_setup_list() -> None:
    from tbmhil.bus import vm
    s = makefile.scan_target(REPO, "vm-setup")
    assert [set(x.packages) for x in s.setup] == [set(vm.APT_PACKAGES)]


def test_pil_packages_are_the_pil_setup_list() -> None:
    from tbmhil.bus import pil
    s = makefile.scan_target(REPO, "pil-setup")
    assert [set(x.packages) for x in s.setup] == [set(pil.APT_PACKAGES)]


def _dpkg(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["dpkg-query", *args], capture_output=True, text=True, timeout=60)


def test_base_packages_are_essential_or_required_in_debian() -> None:
    if shutil.which("dpkg-query") is None:
        pytest.fail("dpkg-query not found: the table describes Debian 12")
    table = Table.load(REPO / "tools" / "commands.toml")
    base = sorted({e["package"] for e in table.commands.values() if e.get("base")})
    for pkg in base:
        r = _dpkg("-W", "-f=${Essential}|${Priority}", pkg)
        assert r.returncode == 0, f"{pkg}: {r.stderr}"
        essential, priority = r.stdout.strip().split("|")
        assert essential == "yes" or priority == "required", f"{pkg}: Essential {essential}, Priority {priority}"


def test_packages_own_their_commands_where_installed() -> None:
    table = Table.load(REPO / "tools" / "commands.toml")
    checked = 0
    for name, e in table.commands.items():
        found = shutil.which(name, path="/usr/local/bin:/usr/bin:/bin:/usr/sbin:/sbin")
        if found is None:
            continue                              # not installed here (an optional name, ...)
        paths = {found, str(Path(found).resolve())}
        paths |= {f"{d}/{name}" for d in ("/bin", "/usr/bin", "/sbin", "/usr/sbin")}
        r = _dpkg("-S", *sorted(paths))
        owners = {o.strip() for line in r.stdout.splitlines() for o in line.split(":", 1)[0].split(",")}
        assert e["package"] in owners, f"{name}: table says {e['package']}, dpkg says {sorted(owners)}"
        checked += 1
    assert checked >= len(table.commands) // 2, "too few of the table's commands are installed to check it"


def test_setup_list_packages_exist_in_debian(report: check.Report) -> None:
    pkgs = sorted(set().union(*report.contexts.values()))
    unknown = []
    for pkg in pkgs:
        if _dpkg("-W", pkg).returncode == 0:
            continue
        r = subprocess.run(["apt-cache", "show", "--no-all-versions", pkg], capture_output=True, text=True,
                           timeout=60)
        if r.returncode != 0 or not r.stdout.strip():
            unknown.append(pkg)
    assert unknown == [], f"not Debian packages (installed or in the apt lists): {unknown}"
