"""Run state as data only: JSON plus NumPy arrays, which loading can never turn into code.

A checkpoint must not be a pickle: run folders are shared, and unpickling a crafted
file runs whatever it names. Instead every piece of a run's state (random generators,
archives, populations, strategy state, genomes as their JSON) is a *state tree* of

* ``None``, ``bool``, ``int``, ``float``, ``str``, ``bytes``;
* NumPy scalars and arrays of a numeric, boolean or string dtype (kept exactly: dtype,
  shape and bits);
* object arrays whose items are such plain values (``None``, ``str``, numbers), as the
  operators and statuses of a batch are;
* ``list``, ``tuple`` and ``dict`` of those (any hashable plain keys).

:func:`encode` turns a tree into one JSON document plus named arrays, :func:`decode`
turns them back, and :func:`write_state_file` / :func:`read_state_file` store them in
one NumPy ``.npz`` file read with ``allow_pickle=False``, beside the SHA-256 of the
document and every array (:func:`state_digest`), which reading checks: a file changed
after it was written is a :class:`StateError`, never a different state. Genomes that
are Python objects (robot morphologies) go through their representation's JSON
(:func:`genomes_state`).

Anything else (a class instance, a function, an object array of objects) is a
:class:`StateError` naming where in the tree it is, when the state is written, not when
it is read.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from qdmod.errors import StateError, UntrustedStateError

__all__ = ["StateError", "UntrustedStateError", "decode", "encode", "generator_from_state",
           "generator_state", "genomes_from_state", "genomes_state", "individuals_from_state",
           "individuals_state", "read_state_file", "state_digest", "write_state_file"]

#: The key under which a special value (array, tuple, dict with non-string keys, NumPy
#: scalar, non-finite float) is tagged in the JSON document.
_TAG = "__qdmod__"
#: The member of a state file that holds the JSON document.
DOCUMENT = "state.json"
#: The member of a state file that holds :func:`state_digest` of the others (hex, ASCII).
DIGEST = "sha256"


def encode(tree: Any) -> tuple[Any, dict[str, np.ndarray]]:
    """A state tree as a JSON-serialisable document and the arrays it refers to.

    Parameters
    ----------
    tree
        A state tree (module docstring).

    Returns
    -------
    document, arrays
        ``json.dumps(document)`` works; ``arrays`` maps the names the document refers
        to (``"a0"``, ``"a1"``, ...) to non-object NumPy arrays.

    Raises
    ------
    StateError
        Naming the path of the first value that is not data.
    """
    arrays: dict[str, np.ndarray] = {}
    return _encode(tree, arrays, "state"), arrays


def _encode(value: Any, arrays: dict[str, np.ndarray], where: str) -> Any:
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, int) and not isinstance(value, np.integer):
        return value
    if isinstance(value, float) and not isinstance(value, np.floating):
        return value if math.isfinite(value) else {_TAG: "float", "value": repr(value)}
    if isinstance(value, np.ndarray):
        return _encode_array(value, arrays, where)
    if isinstance(value, bytes):
        return {_TAG: "bytes",
                "array": _encode_array(np.frombuffer(value, dtype=np.uint8), arrays, where)}
    if isinstance(value, np.generic):
        array = _encode_array(np.asarray(value), arrays, where)
        return {_TAG: "scalar", "array": array}
    if isinstance(value, list):
        return [_encode(v, arrays, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, tuple):
        return {_TAG: "tuple",
                "items": [_encode(v, arrays, f"{where}[{i}]") for i, v in enumerate(value)]}
    if isinstance(value, dict):
        if all(isinstance(k, str) for k in value) and _TAG not in value:
            return {k: _encode(v, arrays, f"{where}.{k}") for k, v in value.items()}
        return {_TAG: "dict", "items": [
            [_encode(k, arrays, f"{where} key {k!r}"), _encode(v, arrays, f"{where}[{k!r}]")]
            for k, v in value.items()]}
    raise StateError(f"{where} is a {type(value).__module__}.{type(value).__qualname__}, "
                     "which a checkpoint cannot store as data")


def _encode_array(array: np.ndarray, arrays: dict[str, np.ndarray], where: str) -> Any:
    if array.dtype == object:
        items = array.ravel().tolist()
        for i, item in enumerate(items):
            plain = item is None or isinstance(item, str | bool) or (
                isinstance(item, int | float) and not isinstance(item, np.generic))
            if not plain:
                raise StateError(f"{where}[{i}] is a {type(item).__qualname__} in an object "
                                 "array; a checkpoint stores only None, str and numbers "
                                 "there (genomes go through genomes_state)")
        return {_TAG: "objects", "shape": list(array.shape),
                "items": [_encode(item, arrays, f"{where}[{i}]")
                          for i, item in enumerate(items)]}
    if array.dtype.hasobject or array.dtype.fields is not None:
        raise StateError(f"{where} has dtype {array.dtype}, which a checkpoint cannot store")
    name = f"a{len(arrays)}"
    arrays[name] = array if array.flags.c_contiguous else array.copy(order="C")
    return {_TAG: "array", "name": name}


def decode(document: Any, arrays: dict[str, np.ndarray]) -> Any:
    """The state tree that :func:`encode` turned into ``document`` and ``arrays``.

    Raises
    ------
    StateError
        A tag that is unknown or refers to a missing array.
    """
    return _decode(document, arrays, "state")


def _decode(value: Any, arrays: dict[str, np.ndarray], where: str) -> Any:
    if isinstance(value, list):
        return [_decode(v, arrays, f"{where}[{i}]") for i, v in enumerate(value)]
    if not isinstance(value, dict):
        return value
    if _TAG not in value:
        return {k: _decode(v, arrays, f"{where}.{k}") for k, v in value.items()}
    kind = value[_TAG]
    try:
        if kind == "array":
            return arrays[value["name"]]
        if kind == "scalar":
            return _decode(value["array"], arrays, where)[()]
        if kind == "bytes":
            return _decode(value["array"], arrays, where).tobytes()
        if kind == "float":
            return float(value["value"])
        if kind == "tuple":
            return tuple(_decode(v, arrays, f"{where}[{i}]")
                         for i, v in enumerate(value["items"]))
        if kind == "dict":
            return {_hashable(_decode(k, arrays, where)): _decode(v, arrays, where)
                    for k, v in value["items"]}
        if kind == "objects":
            items = [_decode(v, arrays, f"{where}[{i}]") for i, v in enumerate(value["items"])]
            out = np.empty(len(items), dtype=object)
            out[:] = items
            return out.reshape(value["shape"])
    except (KeyError, TypeError, ValueError) as exc:
        raise StateError(f"{where} is a malformed {kind!r} entry ({type(exc).__name__}: "
                         f"{exc})") from None
    raise StateError(f"{where} has the unknown tag {kind!r}")


def _hashable(key: Any) -> Any:
    return key.item() if isinstance(key, np.ndarray) and key.ndim == 0 else key


def state_digest(members: dict[str, np.ndarray]) -> str:
    """The SHA-256 of a state file's members: each one's name, dtype, shape and bytes.

    Parameters
    ----------
    members : dict
        Member name -> array (the document's UTF-8 bytes as ``uint8`` and the arrays),
        without :data:`DIGEST`.

    Returns
    -------
    str
        64 hex digits; the members' order does not matter.
    """
    digest = hashlib.sha256(b"qdmod.state\0")
    for name in sorted(members):
        array = np.ascontiguousarray(members[name])
        header = json.dumps([name, array.dtype.str, list(array.shape)]).encode()
        data = array.tobytes()
        for part in (header, data):
            digest.update(len(part).to_bytes(8, "little"))
            digest.update(part)
    return digest.hexdigest()


def write_state_file(file: Any, tree: Any) -> None:
    """Writes ``tree`` to ``file`` (a path or a binary file) as one ``.npz``.

    The archive holds :data:`DOCUMENT`, the JSON document as UTF-8 bytes, beside the
    arrays, and :data:`DIGEST`, their SHA-256 (:func:`state_digest`).

    Raises
    ------
    StateError
        If ``tree`` holds something that is not data (nothing is written then).
    """
    document, arrays = encode(tree)
    text = json.dumps(document, allow_nan=False, separators=(",", ":"))
    payload: dict[str, Any] = {
        DOCUMENT.removesuffix(".json"): np.frombuffer(text.encode(), dtype=np.uint8), **arrays}
    members: dict[str, Any] = {**payload, DIGEST: np.frombuffer(
        state_digest(payload).encode(), dtype=np.uint8)}
    np.savez(file, **members)  # (no allow_pickle: NumPy < 2.1 would store it as a member)


def _reason(exc: BaseException) -> str:
    """Why NumPy could not read a state file, without its advice to unpickle it.

    NumPy says how to load pickled data "unsafely" (``allow_pickle=True``); a qdmod state
    file never holds a pickle, so the advice would only lead a reader to run the file's
    code.
    """
    text = " ".join(str(exc).split())
    if "allow_pickle" in text or "pickled" in text:
        return ("it holds pickled Python objects, which a qdmod state file never does; "
                "it was not written by qdmod or was altered, and is not loaded")
    return f"{type(exc).__name__}: {text}"


def read_state_file(file: str | Path | io.BufferedIOBase, require_digest: bool = True) -> Any:
    """The state tree in a file written by :func:`write_state_file`.

    The file is read with ``allow_pickle=False``: whatever it holds, reading it runs no
    code of its own. Its members are checked against the SHA-256 it holds.

    Parameters
    ----------
    file : str, Path or binary file
        The ``.npz`` file.
    require_digest : bool
        Whether a file without a SHA-256 (written before there was one) is an error.

    Raises
    ------
    StateError
        The file is not such an archive, is truncated or corrupt (a zip CRC or its
        SHA-256 that does not match), has no SHA-256 (with ``require_digest``), or its
        document does not decode.
    OSError
        The file cannot be opened.
    """
    key = DOCUMENT.removesuffix(".json")
    try:
        with np.load(file, allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
    except OSError:
        raise
    except Exception as exc:  # a malformed file, whatever part of it (data only: no code ran)
        raise StateError(f"not a qdmod state file ({_reason(exc)})") from None
    recorded = arrays.pop(DIGEST, None)
    if recorded is None:
        if require_digest:
            raise StateError(f"it holds no SHA-256 (no {DIGEST} member) to check it against")
    elif recorded.dtype != np.uint8 or recorded.ndim != 1 \
            or recorded.tobytes() != state_digest(arrays).encode():
        raise StateError("it does not match its SHA-256: it was changed after it was written")
    text = arrays.pop(key, None)
    if text is None or text.dtype != np.uint8 or text.ndim != 1:
        raise StateError(f"not a qdmod state file (no {DOCUMENT})")
    try:
        document = json.loads(text.tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise StateError(f"its {DOCUMENT} is not valid JSON ({exc})") from None
    return decode(document, arrays)


# -- the state of common parts ------------------------------------------------------


def generator_state(rng: np.random.Generator) -> dict[str, Any]:
    """A NumPy generator's full state (its bit generator's ``state`` dict)."""
    return dict(rng.bit_generator.state)


def generator_from_state(state: dict[str, Any]) -> np.random.Generator:
    """A new NumPy generator in the state :func:`generator_state` recorded.

    Raises
    ------
    StateError
        An unknown bit generator or a malformed state.
    """
    name = state.get("bit_generator") if isinstance(state, dict) else None
    factory: Callable[[], np.random.BitGenerator] | None = getattr(np.random, str(name), None)
    if not isinstance(name, str) or factory is None or not (
            isinstance(factory, type) and issubclass(factory, np.random.BitGenerator)):
        raise StateError(f"unknown bit generator {name!r} in a generator state")
    bit_generator = factory()
    try:
        bit_generator.state = state
    except (TypeError, ValueError, KeyError) as exc:
        raise StateError(f"malformed {name} state: {exc}") from None
    return np.random.Generator(bit_generator)


def genomes_state(genomes: np.ndarray, representation: Any) -> dict[str, Any]:
    """A batch of genomes as data: the array itself, or each object genome's JSON.

    Parameters
    ----------
    genomes : numpy.ndarray
        ``(n, ...)`` genomes of ``representation``.
    representation : qdmod.Representation
        Its ``serialize`` turns an object genome into text.
    """
    if genomes.dtype != object:
        return {"array": genomes}
    return {"json": [None if g is None else representation.serialize(g) for g in genomes]}


def genomes_from_state(state: dict[str, Any], representation: Any) -> np.ndarray:
    """The genomes :func:`genomes_state` recorded, as the representation's batch.

    Raises
    ------
    StateError
        Neither an array nor a list of JSON texts.
    """
    if isinstance(state, dict) and isinstance(state.get("array"), np.ndarray):
        array: np.ndarray = state["array"]
        return array
    texts = state.get("json") if isinstance(state, dict) else None
    if not isinstance(texts, list):
        raise StateError("a genome batch must hold an 'array' or a 'json' list")
    out = np.empty(len(texts), dtype=object)
    out[:] = [None if t is None else representation.deserialize(t) for t in texts]
    return out


#: The columns of an :class:`~qdmod.individuals.Individuals` besides its genomes.
_COLUMNS = ("parents", "operators", "ids", "births", "fitness", "descriptors", "status",
            "errors")


def individuals_state(batch: Any, representation: Any) -> dict[str, Any]:
    """A batch of :class:`~qdmod.individuals.Individuals` as data (genomes as JSON).

    An ``errors`` column is kept as text: an error object becomes its message.
    """
    state: dict[str, Any] = {"genomes": genomes_state(batch.genomes, representation)}
    for name in _COLUMNS:
        column = getattr(batch, name)
        if name == "errors" and column is not None:
            column = _texts(column)
        state[name] = column
    return state


def _texts(column: np.ndarray) -> np.ndarray:
    out = np.empty(len(column), dtype=object)
    out[:] = [e if e is None or isinstance(e, str) else str(e) for e in column]
    return out


def individuals_from_state(state: dict[str, Any], representation: Any) -> Any:
    """The :class:`~qdmod.individuals.Individuals` that :func:`individuals_state` recorded.

    Raises
    ------
    StateError
        A missing column.
    """
    from qdmod.individuals import Individuals

    if not isinstance(state, dict) or any(k not in state for k in ("genomes", *_COLUMNS)):
        raise StateError(f"a batch of individuals must hold genomes and {', '.join(_COLUMNS)}")
    try:
        return Individuals(genomes=genomes_from_state(state["genomes"], representation),
                           **{name: state[name] for name in _COLUMNS})
    except (TypeError, ValueError) as exc:
        raise StateError(f"a malformed batch of individuals: {exc}") from None
