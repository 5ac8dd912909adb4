"""`python -m quadbench.check SCRIPT`: what the orchestrator runs before it starts a Python
component, so that a missing interpreter, package or module is reported before the run starts
rather than as a crash at tick 0. Exit 0 and nothing printed when the script can start."""

import ast
import importlib.util
import os
import sys


def missing_modules(path):
    """The modules `path` imports at its top level that this interpreter cannot find.

    Only unconditional imports count (an import inside `try`, `if` or a function may be
    optional), and only those before the script first touches `sys.path` (after that, where
    a module comes from is decided at run time)."""
    with open(path, encoding="utf-8") as f:
        source = f.read()
    tree = ast.parse(source, filename=path)
    names = []
    for node in tree.body:
        if "sys.path" in (ast.get_source_segment(source, node) or ""):
            break
        if isinstance(node, ast.Import):
            names.extend(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.append(node.module.split(".")[0])
    # The script's own folder is on sys.path when it runs.
    sys.path.insert(0, os.path.dirname(os.path.abspath(path)))
    return sorted({n for n in names if importlib.util.find_spec(n) is None})


def main(argv):
    if len(argv) != 2:
        print("usage: python -m quadbench.check SCRIPT", file=sys.stderr)
        return 2
    try:
        missing = missing_modules(argv[1])
    except OSError as e:
        print(f"cannot read {argv[1]}: {e.strerror}", file=sys.stderr)
        return 1
    except SyntaxError as e:
        print(f"{argv[1]}:{e.lineno}: {e.msg}", file=sys.stderr)
        return 1
    if missing:
        print(f"{argv[1]} imports {', '.join(missing)}, which {sys.executable} cannot find", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
