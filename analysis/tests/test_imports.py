"""The package's modules import one another without a cycle, counting imports inside
functions too: each declares its subcommand and only ``cli`` gathers them."""

import ast
from pathlib import Path

import vacm_analysis

PACKAGE = Path(vacm_analysis.__file__).parent


def imports(package: Path = PACKAGE) -> dict[str, set[str]]:
    """Module -> the package's modules it imports, anywhere in its source."""
    names = {path.stem for path in package.glob("*.py")}
    graph = {}
    for name in names:
        found = set()
        for node in ast.walk(ast.parse((package / f"{name}.py").read_text())):
            if isinstance(node, ast.Import):
                found |= {
                    a.name.split(".")[1] for a in node.names if a.name.startswith("vacm_analysis.")
                }
            elif isinstance(node, ast.ImportFrom):
                module = node.module or ""
                if node.level == 0:
                    if module.split(".")[0] != "vacm_analysis":
                        continue
                    module = module.removeprefix("vacm_analysis").lstrip(".")
                # "from vacm_analysis import curves" names modules; otherwise the module does.
                found |= {module.split(".")[0]} if module else {a.name for a in node.names}
        graph[name] = found & names
    return graph


def test_no_import_cycle():
    graph = imports()
    assert graph["cli"] >= {"curves", "diagnosis", "report", "table1"}
    done, path = set(), []

    def visit(name):
        assert name not in path, f"import cycle: {' -> '.join([*path, name])}"
        if name in done:
            return
        path.append(name)
        for other in sorted(graph[name]):
            visit(other)
        path.pop()
        done.add(name)

    for name in sorted(graph):
        visit(name)
