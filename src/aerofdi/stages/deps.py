"""What a stage's command reads, found in its source: the aerofdi modules it imports and the params keys.

`dvc repro` reruns a stage only when one of its `deps` or `params` changed, so both must be exactly what
the command reads; tests/test_stages.py holds every dvc.yaml to this. The imports are found statically
and conservatively: an import inside a function counts (it may run), and so do every package
`__init__.py` that Python executes on the way to a module and every sibling module that a module names
as a file (the diagnoser's MLflow model code, which `register` logs and serving runs).
The params keys are the attribute chains read on what `load_params(...)` returns in the stage module,
followed into that module's own functions. Library functions receive sections, never the whole `Params`,
so the chain at the call is all they can read; a stage that lets the whole `Params` escape, or a module
it reaches that takes one or calls `load_params` itself, is an error: its reads would not be seen.

    python -m aerofdi.stages.deps aerofdi.stages.classify     # the deps and params a stage should list
"""

from __future__ import annotations

import ast
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path

SRC = Path(__file__).resolve().parents[2]  # the folder that holds the aerofdi package
LOADER = "load_params"
WHOLE = "Params"
Function = ast.FunctionDef | ast.AsyncFunctionDef


class StageDepsError(ValueError):
    """A stage whose params reads cannot be seen in its source; lists every place."""


@dataclass(frozen=True)
class StageReads:
    files: frozenset[Path]  # every source file of the package the command may execute
    params: frozenset[str]  # the params keys it reads, none inside another


def stage_reads(module: str, src: Path = SRC) -> StageReads:
    """The source files and params keys of `python -m module`, with `src` the folder of its package."""
    modules = imported_modules(module, src)
    if module not in modules:
        raise StageDepsError(f"{module}: no such module under {src}")
    problems = [p for name, path in modules.items() if name != module for p in _whole_params(path)]
    keys, escapes = params_read(modules[module])
    if problems + escapes:
        raise StageDepsError(
            f"{module}: its params reads cannot be seen:\n  " + "\n  ".join(problems + escapes)
        )
    return StageReads(frozenset(modules.values()), frozenset(keys))


def imported_modules(module: str, src: Path = SRC) -> dict[str, Path]:
    """Every module of `module`'s top-level package that importing it may execute, with its file."""
    top = module.split(".")[0]
    found: dict[str, Path] = {}
    todo = [module]
    while todo:
        parts = todo.pop().split(".")
        for name in (".".join(parts[:i]) for i in range(1, len(parts) + 1)):  # each package on the way
            path = _module_file(name, src)
            if name in found or path is None:  # None: a name imported from a module, not a module
                continue
            found[name] = path
            todo += [n for n in _imports(path, name) if n.split(".")[0] == top]
    return found


def _module_file(name: str, src: Path) -> Path | None:
    base = src.joinpath(*name.split("."))
    return next((p for p in (base.with_suffix(".py"), base / "__init__.py") if p.is_file()), None)


@cache
def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(), str(path))


def _imports(path: Path, name: str) -> set[str]:
    """The absolute names the file's imports name (`from a import b`: a and a.b), anywhere in it.

    Also the sibling modules it names as files (`"model_code.py"`: MLflow logs and runs that file).
    """
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    names = set()
    for node in ast.walk(_tree(path)):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value.endswith(".py"):
            if (path.parent / node.value).is_file() and node.value[:-3].isidentifier():
                names.add(f"{package}.{node.value[:-3]}")
        elif isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: up from this module's package
                anchor = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{anchor}.{base}".rstrip(".")
            names |= {base} | {f"{base}.{alias.name}" for alias in node.names if alias.name != "*"}
    return names


def _whole_params(path: Path) -> list[str]:
    """The functions of a library module that take the whole Params, and its calls of load_params."""
    out = []
    for node in ast.walk(_tree(path)):
        if isinstance(node, Function | ast.Lambda):
            args = node.args
            for arg in [*args.posonlyargs, *args.args, *args.kwonlyargs, args.vararg, args.kwarg]:
                if arg is not None and arg.annotation is not None and _names_whole(arg.annotation):
                    out.append(
                        f"{path}:{node.lineno}: {getattr(node, 'name', 'lambda')} takes the whole {WHOLE}"
                    )
        elif isinstance(node, ast.Call) and _called(node) == LOADER:
            out.append(f"{path}:{node.lineno}: calls {LOADER} itself")
    return out


def _names_whole(annotation: ast.expr) -> bool:
    return any(
        (isinstance(n, ast.Name) and n.id == WHOLE)
        or (isinstance(n, ast.Attribute) and n.attr == WHOLE)
        or (isinstance(n, ast.Constant) and n.value == WHOLE)
        for n in ast.walk(annotation)
    )


def _called(call: ast.Call) -> str | None:
    func = call.func
    return func.id if isinstance(func, ast.Name) else func.attr if isinstance(func, ast.Attribute) else None


def params_read(path: Path) -> tuple[set[str], list[str]]:
    """The params keys a stage module reads, and the places where the whole Params escapes it."""
    tree = _tree(path)
    parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
    functions = {n.name: n for n in tree.body if isinstance(n, Function)}
    keys: set[str] = set()
    escapes: list[str] = []
    followed: set[tuple[str, str]] = set()

    def uses(scope: ast.AST, name: str) -> list[ast.expr]:
        return [
            n
            for n in ast.walk(scope)
            if isinstance(n, ast.Name) and n.id == name and isinstance(n.ctx, ast.Load)
        ]

    def read(node: ast.expr) -> None:
        """Record what is read on `node`, an expression whose value is the whole Params."""
        chain, top = [], node
        while isinstance(parents.get(top), ast.Attribute):
            top = parents[top]
            chain.append(top.attr)
        parent = parents.get(top)
        call = parents.get(parent) if isinstance(parent, ast.keyword) else parent
        if chain and isinstance(parent, ast.Call) and parent.func is top:
            chain.pop()  # a method call (`params.rig.model_copy(...)`) reads the section it is called on
        if chain:
            keys.add(".".join(chain))
        elif isinstance(parent, ast.Assign) and [type(t) for t in parent.targets] == [ast.Name]:
            for use in uses(_scope(parent, parents), parent.targets[0].id):
                read(use)
        elif isinstance(call, ast.Call) and call.func is not top and _called(call) in functions:
            follow(functions[_called(call)], call, top)
        else:
            escapes.append(f"{path}:{top.lineno}: the whole {WHOLE} is used here; pass the sections it reads")

    def follow(function: Function, call: ast.Call, argument: ast.expr) -> None:
        """The stage's own function that receives the whole Params: what it reads on its parameter."""
        names = [a.arg for a in [*function.args.posonlyargs, *function.args.args]]
        at = [k.arg for k in call.keywords if k.value is argument] or [
            names[i] for i, a in enumerate(call.args) if a is argument and i < len(names)
        ]
        if not at or at[0] is None:
            escapes.append(
                f"{path}:{call.lineno}: the whole {WHOLE} passed to {function.name} as *args/**kwargs"
            )
        elif (function.name, at[0]) not in followed:
            followed.add((function.name, at[0]))
            for use in uses(function, at[0]):
                read(use)

    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and _called(node) == LOADER:
            read(node)
    return {k for k in keys if not any(k.startswith(f"{other}.") for other in keys)}, escapes


def _scope(node: ast.AST, parents: dict) -> ast.AST:
    """The function (or module) a name bound at `node` lives in."""
    while node in parents and not isinstance(node, Function):
        node = parents[node]
    return node


def rewrite(text: str, root: Path, src: Path = SRC) -> str:
    """A dvc.yaml's text with every stage's `src/` deps and its params list set to what its command reads.

    Works on the text, so comments, order and the other deps stay as they are: a stage's data and model
    deps come first, then its modules sorted. Params lists that name another file are left alone.
    """
    lines, out, reads = text.splitlines(keepends=True), [], None
    i = 0
    while i < len(lines):
        line, stripped = lines[i], lines[i].strip()
        if stripped.startswith("cmd: python -m "):
            reads = stage_reads(stripped.split()[3], src)
        indent = len(line) - len(line.lstrip())
        if reads is None or stripped not in ("deps:", "params:"):
            out.append(line)
            i += 1
            continue
        j = i + 1
        while j < len(lines) and (not lines[j].strip() or len(lines[j]) - len(lines[j].lstrip()) > indent):
            j += 1
        items = lines[i + 1 : j]
        pad = " " * (indent + 2) + "- "
        if stripped == "deps:":
            kept = [x for x in items if not x.strip().startswith("- src/")]
            names = sorted(f.relative_to(root).as_posix() for f in reads.files)
        elif all(x.strip().startswith("- ") and ":" not in x for x in items):
            kept, names = [], sorted(reads.params)
        else:
            kept, names = items, []
        if kept or names or stripped == "deps:":  # a stage that reads no params lists none
            out += [line, *kept, *(f"{pad}{n}\n" for n in names)]
        i = j
    return "".join(out)


if __name__ == "__main__":
    if sys.argv[1] == "--write":  # python -m aerofdi.stages.deps --write dvc.yaml studies/dvc.yaml
        for name in sys.argv[2:]:
            path = Path(name)
            path.write_text(rewrite(path.read_text(), SRC.parent))
    else:
        reads = stage_reads(sys.argv[1])
        root = SRC.parent
        print("deps:", *sorted(p.relative_to(root).as_posix() for p in reads.files), sep="\n  - ")
        print("params:", *sorted(reads.params), sep="\n  - ")
