"""YAML files read within bounds: a regular file of limited size, a document of limited expansion.

``yaml.safe_load`` shares the object an alias names, so a "billion laughs"
document (nine lists of nine aliases of the list before, nine deep) loads
small; it is everything that walks the values afterwards (validating each
element, building ``repr`` for an error message, writing the configuration
into a bag's provenance) that expands it, for hours and gigabytes. A FIFO or
a device (``/dev/zero``) as the file blocks or grows forever on reading. So
the file is checked before it is opened, read up to a bound, and its
composed node graph is measured as the values will expand it, aliases
counted each time they are used, before anything is built from it.
"""

from __future__ import annotations

import stat
from pathlib import Path
from typing import Any, Final

import yaml

from theodolite_comp.errors import ConfigError

#: The largest parameter file read (a full configuration with a thousand targets is ~100 KB).
MAX_BYTES: Final = 16 * 1024 * 1024
#: The most values a document may expand to, aliases counted at every use.
MAX_EXPANDED_NODES: Final = 1_000_000


def not_a_regular_file(path: Path, what: str, max_bytes: int | None = None) -> str | None:
    """Why ``path`` must not be opened as ``what``, or None (also when it cannot be stat'ed:
    opening it then says why).

    A FIFO blocks the reader until someone writes, a device (``/dev/zero``)
    never ends, a directory is no file; a regular file over ``max_bytes``
    (None: any size) is refused by its size, before a byte is read.
    """
    try:
        info = path.stat()
    except OSError:
        return None
    if not stat.S_ISREG(info.st_mode):
        return f"{what} {path} is {_kind(info.st_mode)}, not a regular file"
    if max_bytes is not None and info.st_size > max_bytes:
        return f"{what} {path} is larger than {max_bytes // (1024 * 1024)} MiB"
    return None


def read_bounded_text(path: Path, what: str) -> str:
    """The text of ``path``: a regular file of at most `MAX_BYTES`, UTF-8.

    Raises:
        ConfigError: not a regular file (a FIFO, a device, a directory), too
            large, unreadable or not UTF-8, naming ``what`` and the path.
    """
    refusal = not_a_regular_file(path, what, MAX_BYTES)
    if refusal is not None:
        raise ConfigError(refusal)
    try:
        with path.open("rb") as handle:
            data = handle.read(MAX_BYTES + 1)
    except OSError as err:
        msg = f"cannot read {what} {path}: {err.strerror or err}"
        raise ConfigError(msg) from None
    if len(data) > MAX_BYTES:  # grown since it was measured
        msg = f"{what} {path} is larger than {MAX_BYTES // (1024 * 1024)} MiB"
        raise ConfigError(msg)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        msg = f"{what} {path} is not UTF-8 text (byte {err.start + 1})"
        raise ConfigError(msg) from None


def load_bounded_yaml(path: Path, what: str) -> Any:
    """The YAML document of ``path`` (`yaml.safe_load`'s values), read within the bounds above.

    Raises:
        ConfigError: `read_bounded_text`'s, invalid YAML, or a document
            expanding to more than `MAX_EXPANDED_NODES` values (or recursive).
    """
    text = read_bounded_text(path, what)
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        expanded = _expanded_size(node, f"{what} {path}")
        if expanded > MAX_EXPANDED_NODES:
            msg = (
                f"{what} {path} expands to more than {MAX_EXPANDED_NODES:,} values "
                "(YAML aliases used over and over); refusing to read it"
            )
            raise ConfigError(msg)
        return loader.construct_document(node)
    except yaml.YAMLError as err:
        msg = f"{path} is not valid YAML: {_one_line(err)}"
        raise ConfigError(msg) from None
    except RecursionError:
        msg = f"{what} {path} is nested too deeply to read"
        raise ConfigError(msg) from None
    except ConfigError:
        raise
    except ValueError as err:  # a value the constructor refuses: an int of 4300+ digits
        msg = f"{what} {path} holds a value that cannot be read: {err}"
        raise ConfigError(msg) from None
    finally:
        loader.dispose()


def _expanded_size(root: yaml.Node, where: str) -> int:
    """How many values ``root`` expands to, each alias counted at every use.

    Memoised on the node, so the work is linear in the composed graph; a node
    reached again while it is being measured is a recursive alias.
    """
    sizes: dict[int, int] = {}
    open_nodes: set[int] = set()

    def size(node: yaml.Node) -> int:
        key = id(node)
        if key in sizes:
            return sizes[key]
        if key in open_nodes:
            msg = f"{where}: a YAML alias refers to the value that holds it"
            raise ConfigError(msg)
        open_nodes.add(key)
        if isinstance(node, yaml.SequenceNode):
            children = list(node.value)
        elif isinstance(node, yaml.MappingNode):
            children = [part for pair in node.value for part in pair]
        else:
            children = []
        total = 1
        for child in children:
            total += size(child)
            if total > MAX_EXPANDED_NODES:
                break  # over the bound already: no need to know by how much
        open_nodes.discard(key)
        sizes[key] = total
        return total

    return size(root)


def _one_line(err: yaml.YAMLError) -> str:
    """PyYAML's message (several lines quoting the text) as one: what, and where."""
    if not isinstance(err, yaml.MarkedYAMLError):
        return " ".join(str(err).split())
    what = "; ".join(str(part) for part in (err.context, err.problem) if part)
    mark = err.problem_mark or err.context_mark
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    return f"{what or 'not YAML'}{where}"


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "a file of another kind"
