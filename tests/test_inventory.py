"""Every public function and every CLI command, option and choice is exercised by a test.

The inventory is built from the code itself: the argparse parsers of ``bclss`` and
``bclss-tables`` (every subcommand, every option string, every value of a ``choices``
option), the lazy public surface of :mod:`bclss_runtime` (``_PUBLIC``, the error classes)
and the ``__all__`` functions and classes of the generator's modules. What the tests
exercise is read from their sources (``ast``), not declared: an option counts only where its
string stands in an argument list that a test passes to a command-line entry point
(``main``, ``run_cli``, ``subprocess.run`` ... or a helper of the same file that forwards
its argument to one), directly, through a local variable or through
``pytest.mark.parametrize``; a function counts only where a test calls it, imported from
its own module. Either way the enclosing function must check something beyond the exit
status (an ``assert`` that is not just ``main(...) == 0``, ``pytest.raises``,
``np.testing``). Nothing can be ticked off without writing the call.

``python -m tests.test_inventory [TESTS_DIR]`` prints the inventory and what is missing.
"""

import argparse
import ast
import inspect
import pathlib
import sys

TESTS = pathlib.Path(__file__).resolve().parent
RUNNERS = {"main", "run_cli", "start_cli", "run", "Popen", "check_output", "check_call"}
"""Callables whose argument list is a command line (subprocess.run etc. by attribute name)."""
GENERATOR_MODULES = ("arithmetic", "boundary_search", "box_spline", "build_tables", "chart_tables", "cli",
                     "distributed", "eigen_tables", "eigenfunctions", "eigenstructure", "local_net",
                     "shape_chart", "stencils", "table1", "table_writer")
CHECKS = {"raises", "warns", "approx", "assert_array_equal", "assert_allclose", "assert_equal",
          "assert_array_less", "assert_almost_equal", "assert_array_almost_equal", "fail"}


# ------------------------------------------------------------------ the inventory
def _subparsers(parser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _options(prog, sub, parser):
    items = []
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        if not action.option_strings:
            continue  # positionals: every call of the subcommand gives them
        name = max(action.option_strings, key=len)
        items.append((prog, sub, name))
        for choice in action.choices or ():
            items.append((prog, sub, f"{name}={choice}"))
    return items


def cli_programs():
    """{program: argparse parser} of both command-line tools."""
    from bclss_runtime.cli import build_parser as runtime_parser
    from generator.cli import build_parser as generator_parser

    return {"bclss": runtime_parser(), "bclss-tables": generator_parser()}


def cli_inventory():
    """Sorted (program, subcommand or '', option or option=choice or '') items."""
    items = []
    for prog, parser in cli_programs().items():
        items += _options(prog, "", parser)
        for sub, p in _subparsers(parser).items():
            items.append((prog, sub, ""))
            items += _options(prog, sub, p)
    return sorted(set(items))


def function_inventory():
    """Sorted (module, name) of the public functions and classes."""
    import bclss_runtime
    from bclss_runtime import errors

    items = [("bclss_runtime." + mod, name) for name, mod in bclss_runtime._PUBLIC.items()]
    items += [("bclss_runtime.errors", name) for name in bclss_runtime.__all__
              if inspect.isclass(getattr(errors, name, None))]
    for mod in GENERATOR_MODULES:
        source = (TESTS.parent / "generator" / f"{mod}.py").read_text()
        for node in ast.parse(source).body:
            if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "__all__" for t in node.targets):
                defs = {n.name for n in ast.parse(source).body
                        if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
                items += [("generator." + mod, name) for name in ast.literal_eval(node.value) if name in defs]
    return sorted(set(items))


# ------------------------------------------------------------------ what the tests exercise
def _strings(node, env):
    """The string tokens of an argument-list expression (None for an unknown token)."""
    if isinstance(node, (ast.List, ast.Tuple)):
        out = []
        for elt in node.elts:
            if isinstance(elt, ast.Starred):
                inner = _strings(elt.value, env)
                out += inner if inner is not None else [None]
            elif isinstance(elt, ast.Constant) and isinstance(elt.value, str):
                out.append(elt.value)
            else:
                out.append(None)
        return out
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
        a, b = _strings(node.left, env), _strings(node.right, env)
        return None if a is None or b is None else a + b
    if isinstance(node, ast.Name) and node.id in env:
        return env[node.id]
    return None


def _argv_candidates(node, env):
    """Every argument list a runner call may receive (parametrized names give several)."""
    if isinstance(node, ast.Name) and node.id in env and isinstance(env[node.id], _Several):
        return list(env[node.id])
    if isinstance(node, (ast.List, ast.Tuple)):  # [..., *argv, x] with a parametrized / looped argv or x
        for e in node.elts:
            inner = e.value if isinstance(e, ast.Starred) else e
            if isinstance(inner, ast.Name) and isinstance(env.get(inner.id), _Several):
                name = inner.id
                variants = [v if isinstance(e, ast.Starred) else [v] for v in env[name]]
                return [s for variant in variants for s in _argv_candidates(
                    _substitute(node, name), {**env, name: variant})]
    got = _strings(node, {k: v for k, v in env.items() if not isinstance(v, _Several)})
    return [got] if got is not None else []


def _substitute(node, name):
    """``node`` with a plain ``name`` element made ``*name`` (its value is now a list)."""
    elts = [ast.Starred(value=e, ctx=ast.Load()) if isinstance(e, ast.Name) and e.id == name else e
            for e in node.elts]
    return ast.List(elts=elts, ctx=ast.Load())


class _Several(list):
    """The values of a parametrized argument."""


def _parametrized(func):
    env = {}
    for dec in func.decorator_list:
        if not (isinstance(dec, ast.Call) and getattr(dec.func, "attr", "") == "parametrize" and len(dec.args) >= 2):
            continue
        if not isinstance(dec.args[0], ast.Constant):
            continue
        names = [s.strip() for s in dec.args[0].value.split(",")]
        values = dec.args[1]
        if not isinstance(values, (ast.List, ast.Tuple)):
            continue
        for i, name in enumerate(names):
            variants = _Several()
            for v in values.elts:
                if isinstance(v, ast.Call) and getattr(v.func, "attr", "") == "param" and v.args:
                    v = v.args[0] if len(names) == 1 else ast.Tuple(elts=list(v.args), ctx=ast.Load())
                item = v if len(names) == 1 else (v.elts[i] if isinstance(v, ast.Tuple) and i < len(v.elts) else None)
                if isinstance(item, ast.Constant) and isinstance(item.value, str):
                    variants.append(item.value)  # a single token
                    continue
                s = _strings(item, {}) if item is not None else None
                if s is not None:
                    variants.append(s)
            if variants:
                env[name] = variants
    return env


def _local_lists(func):
    """Argument lists bound to local names: ``argv = [...]``, ``for a, b in ((x, [...]), ...)``."""
    env = {}
    for node in ast.walk(func):
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            s = _strings(node.value, env)
            if s is not None:
                env[node.targets[0].id] = s
        elif isinstance(node, ast.For) and isinstance(node.iter, (ast.List, ast.Tuple)):
            names = ([node.target.id] if isinstance(node.target, ast.Name) else
                     [t.id if isinstance(t, ast.Name) else None for t in getattr(node.target, "elts", [])])
            for i, name in enumerate(names):
                variants = _Several()
                for elt in node.iter.elts:
                    item = elt if len(names) == 1 else (elt.elts[i] if isinstance(elt, (ast.Tuple, ast.List))
                                                        and i < len(elt.elts) else None)
                    if isinstance(item, ast.Constant) and isinstance(item.value, str):
                        variants.append(item.value)
                        continue
                    s = _strings(item, env) if item is not None else None
                    if s is not None:
                        variants.append(s)
                if name and variants:
                    env[name] = variants
    return env


def _call_name(call):
    f = call.func
    return f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None


def _checks(func, runners):
    """Does the function check a result beyond a command's exit status?"""
    for node in ast.walk(func):
        if isinstance(node, ast.Assert):
            t = node.test
            status_only = (isinstance(t, ast.Compare) and isinstance(t.left, ast.Call)
                           and _call_name(t.left) in runners and all(isinstance(c, ast.Constant) for c in t.comparators))
            if not status_only:
                return True
        if isinstance(node, ast.Call) and _call_name(node) in CHECKS:
            return True
    return False


def _functions(tree):
    return [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]


def _forwarders(tree):
    """Helpers of a test file that pass one of their parameters on to a runner (or to another forwarder)."""
    runners = set(RUNNERS)
    while True:
        new = set()
        for func in _functions(tree):
            params = {a.arg for a in func.args.args + func.args.kwonlyargs}
            if func.args.vararg:
                params.add(func.args.vararg.arg)
            for node in ast.walk(func):
                if isinstance(node, ast.Call) and _call_name(node) in runners and func.name not in runners:
                    args = list(node.args) + [k.value for k in node.keywords if k.arg in ("args", "argv")]
                    for a in args:
                        names = {n.id for n in ast.walk(a) if isinstance(n, ast.Name)}
                        if names & params:
                            new.add(func.name)
        if not new - runners:
            return runners
        runners |= new


def _match(parser, tokens):
    """Items (subcommand, option / option=choice / '') a command line names."""
    subs = _subparsers(parser)
    out, sub, p = set(), "", parser
    it = iter(range(len(tokens)))
    for i in it:
        tok = tokens[i]
        if tok is None:
            continue
        if not sub and tok in subs:
            sub, p = tok, subs[tok]
            out.add((sub, ""))
            continue
        if not tok.startswith("-") or tok == "-":
            continue
        name, _, value = tok.partition("=")
        action = p._option_string_actions.get(name)
        if action is None:
            continue
        opt = max(action.option_strings, key=len)
        out.add((sub, opt))
        if action.choices:
            if not value and action.nargs != 0 and i + 1 < len(tokens):
                value = tokens[i + 1]
            if value in action.choices:
                out.add((sub, f"{opt}={value}"))
    return out


def exercised(tests_dir=TESTS):
    """(cli items, function items) that checked test code exercises, from the sources."""
    programs = cli_programs()
    owner = {sub: prog for prog, parser in programs.items() for sub in _subparsers(parser)}
    functions = function_inventory()
    by_name = {}
    for mod, name in functions:
        by_name.setdefault(name, []).append(mod)
    cli, funcs = set(), set()
    for path in sorted(pathlib.Path(tests_dir).rglob("*.py")):
        if path.name == "test_inventory.py":
            continue
        tree = ast.parse(path.read_text())
        runners = _forwarders(tree)
        imported = {}  # local name -> module it is imported from (aliases resolved)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module:
                for a in node.names:
                    imported[a.asname or a.name] = (node.module, a.name)
            elif isinstance(node, ast.Import):
                for a in node.names:
                    imported[a.asname or a.name.split(".")[0]] = (a.name if a.asname else a.name.split(".")[0], None)
        for func in _functions(tree):
            if not _checks(func, runners):
                continue
            env = {**_local_lists(func), **_parametrized(func)}
            for node in ast.walk(func):
                if not isinstance(node, ast.Call):
                    continue
                name = _call_name(node)
                if name in runners:
                    args = list(node.args[:1]) + [k.value for k in node.keywords if k.arg in ("args", "argv")]
                    for a in args:
                        for tokens in _argv_candidates(a, env):
                            progs = {owner[t] for t in tokens if t in owner}
                            if not progs and any(t in ("--version",) for t in tokens):
                                progs = _program_of(path, tree, imported)
                            for prog in progs:
                                for sub, opt in _match(programs[prog], tokens):
                                    cli.add((prog, sub, opt))
                for mod in _function_modules(node, name, by_name, imported):
                    funcs.add((mod, name))
    return cli, funcs


def _program_of(path, tree, imported):
    """Programs a subcommand-less command line (``--version``) in this file may address."""
    progs = set()
    for local, (mod, orig) in imported.items():
        if orig == "main" or local == "main":
            progs |= {"bclss"} if mod.startswith("bclss_runtime") else {"bclss-tables"} if mod.startswith("generator") else set()
    text = path.read_text()
    if '"bclss-tables"' in text or "generator.cli" in text:
        progs.add("bclss-tables")
    return progs or {"bclss"}


def _function_modules(call, name, by_name, imported):
    """Inventory modules a call of ``name`` resolves to, by the file's imports."""
    mods = by_name.get(name)
    if not mods:
        return []
    f = call.func
    if isinstance(f, ast.Name):
        src = imported.get(name)
        if src is None:
            return []
        return [m for m in mods if src[0] == m or (src[0] == "bclss_runtime" and m.startswith("bclss_runtime."))]
    if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name):
        src = imported.get(f.value.id)
        if src is None:
            return []
        module = src[0] if src[1] is None else f"{src[0]}.{src[1]}"
        return [m for m in mods if module == m or (module == "bclss_runtime" and m.startswith("bclss_runtime."))]
    return []


def _references(tests_dir=TESTS):
    """Classes count where a checked test names them (pytest.raises(MeshError), isinstance)."""
    classes = set()
    for mod, name in function_inventory():  # read from the sources: no import of the generator (sympy)
        tree = ast.parse((TESTS.parent / (mod.replace(".", "/") + ".py")).read_text())
        if any(isinstance(n, ast.ClassDef) and n.name == name for n in tree.body):
            classes.add((mod, name))
    found = set()
    for path in sorted(pathlib.Path(tests_dir).rglob("*.py")):
        if path.name == "test_inventory.py":
            continue
        tree = ast.parse(path.read_text())
        imported = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module:
                for a in node.names:
                    imported[a.asname or a.name] = (node.module, a.name)
        runners = _forwarders(tree)
        for func in _functions(tree):
            if not _checks(func, runners):
                continue
            for node in ast.walk(func):
                if isinstance(node, ast.Name) and node.id in imported:
                    m, orig = imported[node.id]
                    for mod, name in classes:
                        if name == orig and (m == mod or (m == "bclss_runtime" and mod.startswith("bclss_runtime."))):
                            found.add((mod, name))
    return found


def missing(tests_dir=TESTS):
    """(cli items, function items) of the inventory that no checked test exercises."""
    cli, funcs = exercised(tests_dir)
    funcs |= _references(tests_dir)
    return sorted(set(cli_inventory()) - cli), sorted(set(function_inventory()) - funcs)


# ------------------------------------------------------------------ the tests
def test_inventory_is_built_from_the_code():
    """The inventory holds what the parsers and modules have (a sample that must be there),
    so an empty or stale inventory cannot pass."""
    cli = cli_inventory()
    for item in [("bclss", "correct", "--method=symmetric"), ("bclss", "correct", "--isolation-steps"),
                 ("bclss", "", "--version"), ("bclss-tables", "chart", "--dpi"), ("bclss", "batch", "--task=classify"),
                 ("bclss-tables", "generate", "--no-charts"), ("bclss", "info", "")]:
        assert item in cli
    assert len(cli) > 80
    funcs = function_inventory()
    for item in [("bclss_runtime.subdivision", "subdivide"), ("bclss_runtime.errors", "MeshError"),
                 ("generator.shape_chart", "valence_chart"), ("generator.table1", "table1_from_scratch")]:
        assert item in funcs


def test_the_scan_sees_calls_it_must_and_ignores_unchecked_ones(tmp_path):
    """Negative controls: an option in a status-only test, in a list no entry point gets,
    or a function called from an unrelated import does not count; a checked call does."""
    (tmp_path / "test_x.py").write_text(
        "from bclss_runtime.cli import main\n"
        "from bclss_runtime.subdivision import subdivide\n"
        "from somewhere import limit_normals\n"
        "import pytest\n"
        "def test_a():\n    assert main(['correct', 'm.obj', '-o', 'x.obj', '--eps', '1']) == 0\n"
        "def test_b():\n    argv = ['classify', 'm.obj', '--json']\n    limit_normals(1)\n    assert 'x' in main(argv)\n"
        "@pytest.mark.parametrize('argv', [['subdivide', 'm', '-o', 'o', '--scheme', 'loop']])\n"
        "def test_c(argv):\n    unused = ['figure', '--view', '1,2']\n    V = subdivide(1)\n    assert main(argv) == 0 and V\n")
    cli, funcs = exercised(tmp_path)
    assert ("bclss", "classify", "--json") in cli and ("bclss", "subdivide", "--scheme=loop") in cli
    assert ("bclss", "correct", "--eps") not in cli  # status only
    assert ("bclss", "figure", "--view") not in cli  # never passed to main
    assert ("bclss_runtime.subdivision", "subdivide") in funcs
    assert ("bclss_runtime.limit", "limit_normals") not in funcs  # another module's name


def test_every_command_option_and_function_is_exercised():
    """Issue 15: every CLI command, option and choice, every public function has a checked test."""
    cli, funcs = missing()
    assert not cli and not funcs, (
        f"{len(cli)} command-line items and {len(funcs)} functions no checked test exercises:\n"
        + "\n".join(" ".join(x for x in item if x) for item in cli)
        + "\n" + "\n".join(f"{m}.{n}" for m, n in funcs))


if __name__ == "__main__":  # pragma: no cover
    root = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else TESTS
    cli_all, fn_all = cli_inventory(), function_inventory()
    cli_missing, fn_missing = missing(root)
    print(f"command-line items: {len(cli_all) - len(cli_missing)} of {len(cli_all)} exercised")
    print(f"functions and classes: {len(fn_all) - len(fn_missing)} of {len(fn_all)} exercised")
    for item in cli_missing:
        print("  missing:", " ".join(x for x in item if x))
    for m, n in fn_missing:
        print(f"  missing: {m}.{n}")
