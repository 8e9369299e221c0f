"""Worker processes from an unguarded script's top level are refused with one clear error.

The processes engine's workers import the main script again; a study called
at the script's top level (outside ``if __name__ == "__main__":``) would run
again in each worker.  Before, the pool broke twice (two tracebacks) and the
study fell back to serial; now the call is refused before a pool starts,
naming the script's line.  A guarded script, a package's ``__main__`` and
``python -c`` run normally.
"""

import subprocess
import sys
import textwrap

import pytest

from samara_ctrl.population import _main_guard

CALL = ("from samara_ctrl.population.engines import run_tasks\n"
        "print(run_tasks(abs, [-1, -2, -3], engine='processes', n_jobs=2))\n")


def _run(args, cwd):
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


@pytest.mark.parametrize("src, line, guarded", [
    ("x = 1\nif __name__ == '__main__':\n    run()\n", 3, True),
    ("x = 1\nif '__main__' == __name__:\n    run()\n", 3, True),
    ("x = 1\nrun()\nif __name__ == '__main__':\n    pass\n", 2, False),
    ("if __name__ != '__main__':\n    run()\n", 2, False),
    ("def f():\n    run()\nf()\n", 3, False),
])
def test_guard_detection(tmp_path, src, line, guarded):
    p = tmp_path / "s.py"
    p.write_text(src)
    assert _main_guard._guarded(str(p), line) is guarded


def test_unguarded_script_is_refused_naming_the_line(tmp_path):
    script = tmp_path / "study.py"
    script.write_text("import sys\n" + CALL)
    r = _run([str(script)], tmp_path)
    assert r.returncode != 0
    assert "InputError" in r.stderr
    assert "study.py again; its line 3 runs at the top level" in r.stderr
    assert "if __name__ == \"__main__\":" in r.stderr and "engine='serial'" in r.stderr
    assert "pool broken" not in r.stderr and "BrokenProcessPool" not in r.stderr


def test_unguarded_call_through_a_function_is_refused(tmp_path):
    script = tmp_path / "study2.py"
    script.write_text(textwrap.dedent("""\
        from samara_ctrl.population.engines import run_tasks

        def main():
            return run_tasks(abs, [-1, -2], engine='processes', n_jobs=2)

        main()
        """))
    r = _run([str(script)], tmp_path)
    assert r.returncode != 0 and "its line 6 runs at the top level" in r.stderr


def test_guarded_script_and_python_c_run(tmp_path):
    script = tmp_path / "ok.py"
    script.write_text("from samara_ctrl.population.engines import run_tasks\n"
                      "if __name__ == '__main__':\n"
                      "    print(run_tasks(abs, [-1, -2, -3], engine='processes', n_jobs=2))\n")
    r = _run([str(script)], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "[1, 2, 3]" in r.stdout and "Warning" not in r.stderr
    r = _run(["-c", CALL], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "[1, 2, 3]" in r.stdout


def test_package_main_is_not_refused(tmp_path):
    pkg = tmp_path / "mypkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "__main__.py").write_text(CALL)
    r = _run(["-m", "mypkg"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "[1, 2, 3]" in r.stdout
