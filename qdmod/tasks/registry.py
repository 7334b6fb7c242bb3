"""Task registry: names and aliases to entry points, plus the plugin hook.

Modelled on :mod:`qdmod.strategies.registry` and gymnasium's ``register`` / ``make``.
Register a task under the ``name`` its :meth:`~qdmod.Task.config` records, with a class,
a function returning a task, or a ``"module:attribute"`` string that is imported only
when the task is first made (so registering the robot task imports no simulator)::

    from qdmod.tasks import make, register_task

    register_task("walks", Walks)                       # or @register_task("walks")
    register_task("maze", "my_package.maze:Maze", aliases=("labyrinth",))
    task = make("walks", max_length=12)

or, from another package, with an entry point in its ``pyproject.toml``::

    [project.entry-points."qdmod.tasks"]
    walks = "my_package.walks:Walks"

Entry points are read the first time a name is looked up that is not yet known (or
when :func:`available_tasks` lists them); their modules are imported only when the
task is made. :func:`from_config` rebuilds a run's task from its ``config.json``
(``config["task"]``), so that ``qdmod analyse`` knows its descriptor space.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

from qdmod.registry import Registry, load_entry_point
from qdmod.task import Task

ENTRY_POINT_GROUP = "qdmod.tasks"

#: Builds a task from keyword parameters: a Task class or a function.
TaskFactory = Callable[..., Task]

T = TypeVar("T", bound=TaskFactory)

#: Every task's factory (or its ``"module:attribute"``) by name and alias.
TASKS: Registry[TaskFactory] = Registry("task", ENTRY_POINT_GROUP)


def _import(entry_point: str) -> Any:
    """The object named by ``"module:attribute"`` (the attribute may be dotted)."""
    return load_entry_point(entry_point)


def _check_name(name: str, factory: Any) -> None:
    """A Task class must record its runs under the name it is registered as."""
    if isinstance(factory, type) and issubclass(factory, Task) and \
            TASKS.normalise(str(factory.name)) != name:
        raise ValueError(
            f"task class {factory.__name__} records its runs as {factory.name!r} (its "
            f"name attribute), so it cannot be registered as {name!r}: set "
            f"{factory.__name__}.name = {name!r} or register it as {factory.name!r}")


@dataclass(frozen=True)
class TaskSpec:
    """A registered task, as gymnasium's ``EnvSpec``.

    Attributes
    ----------
    name : str
        The registered name: what the task's ``config()`` records as ``name``.
    entry_point : str or callable
        A :class:`~qdmod.Task` class, a function returning a task, or
        ``"module:attribute"`` naming one (imported by :meth:`load`).
    aliases : tuple of str
        Other names it is made by (``qdmod run --task`` accepts them too).
    """

    name: str
    entry_point: str | TaskFactory = field(repr=False)
    aliases: tuple[str, ...] = ()

    def load(self) -> TaskFactory:
        """The class or function that builds the task (importing its module if needed).

        Raises
        ------
        ImportError
            The entry point's module or attribute does not exist.
        TypeError
            It names something that is not callable.
        """
        factory = self.entry_point
        if isinstance(factory, str):
            try:
                factory = _import(factory)
            except AttributeError as exc:
                raise ImportError(f"task {self.name!r}: entry point {factory!r} does not "
                                  f"exist ({exc})") from None
            if not callable(factory):
                raise TypeError(f"task {self.name!r}: entry point {self.entry_point!r} is "
                                f"a {type(factory).__name__}, not a Task class or function")
            _check_name(self.name, factory)
        return factory

    @property
    def capabilities(self) -> frozenset[str]:
        """What the tools can do with the task's runs (:attr:`qdmod.Task.capabilities`).

        Empty for a task made by a function, which declares none.
        """
        return frozenset(getattr(self.load(), "capabilities", frozenset()))

    def strategy_defaults(self, strategy: str) -> dict[str, Any]:
        """The parameters the task is made with for ``strategy`` by default.

        ``strategy`` is a registered strategy name or alias; the defaults are the
        task's :attr:`~qdmod.Task.strategy_params` for its registered name (none for a
        strategy the task gives none).
        """
        from qdmod.strategies.registry import strategy_class

        table: dict[str, dict[str, Any]] = getattr(self.load(), "strategy_params", {})
        return dict(table.get(strategy_class(strategy).name, {}))

    def parameters(self) -> tuple[str, ...]:
        """The names of the keyword parameters the task is made with, in order."""
        try:
            signature = inspect.signature(self.load())
        except (TypeError, ValueError):  # no signature to read (a C function)
            return ()
        return tuple(p.name for p in signature.parameters.values()
                     if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY))

    def make(self, **params: Any) -> Task:
        """The task made with ``params`` (see :func:`make`)."""
        factory = self.load()
        _check_parameters(self.name, factory, params)
        try:
            task = factory(**params)
        except Exception as exc:
            exc.add_note(f"(making task {self.name!r} with {params!r})")
            raise
        if not isinstance(task, Task):
            raise TypeError(f"task {self.name!r}: its entry point returned a "
                            f"{type(task).__name__}, not a qdmod.Task")
        return task


def _check_parameters(name: str, factory: TaskFactory, params: Mapping[str, Any]) -> None:
    """Unknown or missing keyword parameters of ``factory``, named with the known ones."""
    try:
        signature = inspect.signature(factory)
    except (TypeError, ValueError):
        return
    accepted = [p for p in signature.parameters.values()
                if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    known = ", ".join(p.name for p in accepted) or "none"
    takes_any = any(p.kind == p.VAR_KEYWORD for p in signature.parameters.values())
    names = {p.name for p in accepted}
    unknown = [k for k in params if k not in names]
    if unknown and not takes_any:
        shown = ", ".join(f"{k!r} (= {params[k]!r})" for k in unknown)
        raise TypeError(f"unknown parameter{'s' if len(unknown) > 1 else ''} {shown} of "
                        f"task {name!r}; its parameters: {known}")
    missing = [p.name for p in accepted if p.default is p.empty and p.name not in params]
    if missing:
        raise TypeError(f"task {name!r} needs the parameter{'s' if len(missing) > 1 else ''} "
                        f"{', '.join(map(repr, missing))}; its parameters: {known}")


def register_task(
    name: str, entry_point: str | TaskFactory | None = None, *, aliases: tuple[str, ...] = ()
) -> Any:
    """Registers a task under ``name`` and ``aliases``; without an entry point, a decorator.

    Parameters
    ----------
    name : str
        The name the task's ``config()`` records (for a Task class: its ``name``
        attribute; a mismatch is an error, as :func:`from_config` would not find it).
    entry_point : str or callable, optional
        A :class:`~qdmod.Task` class, a function of keyword parameters returning a task,
        or ``"module:attribute"`` naming one, imported when the task is first made.
        Without it, ``register_task(name)`` returns a class (or function) decorator.
    aliases : tuple of str
        Other names for it.

    Returns
    -------
    TaskSpec or callable
        The registered spec; the decorator when ``entry_point`` is omitted.

    Raises
    ------
    TypeError
        ``entry_point`` is neither a string nor callable, or a class that is not a Task;
        ``aliases`` is not a tuple of strings.
    ValueError
        ``name`` or an alias is taken by another task, a string entry point is not
        ``"module:attribute"``, or a Task class records another name.
    """
    if entry_point is None:
        def decorator(factory: T) -> T:
            register_task(name, factory, aliases=aliases)
            return factory

        return decorator
    if not isinstance(name, str) or not name.strip():
        raise TypeError(f"a task name must be a non-empty string, got {name!r}")
    key = TASKS.normalise(name)
    if isinstance(aliases, str) or not all(isinstance(a, str) for a in aliases):
        raise TypeError(f"task {name!r}: aliases must be a tuple of names, got {aliases!r}")
    if isinstance(entry_point, str):
        module, colon, attribute = entry_point.partition(":")
        if not (colon and module.strip() and attribute.strip()):
            raise ValueError(f"task {name!r}: entry point {entry_point!r} is not "
                             "'module:attribute'")
    elif isinstance(entry_point, type) and not issubclass(entry_point, Task):
        raise TypeError(f"task {name!r}: {entry_point!r} is not a subclass of qdmod.Task")
    elif not callable(entry_point):
        raise TypeError(f"task {name!r}: entry point must be a Task class, a function or "
                        f"'module:attribute', got {entry_point!r}")
    _check_name(key, entry_point)
    TASKS.register(key, entry_point, tuple(aliases))
    spec = task_spec(key)
    return spec


def available_tasks() -> dict[str, list[str]]:
    """Registered names, each with its aliases (entry points included)."""
    return TASKS.names()


def task_spec(name: str) -> TaskSpec:
    """The spec registered under ``name`` or one of its aliases.

    Raises
    ------
    TypeError
        ``name`` is not a string.
    ValueError
        No task is registered under it; the message lists those that are.
    """
    key = TASKS.key(name)
    return TaskSpec(key, TASKS.entry(key), TASKS.aliases(key))


def task_capabilities(task: str | Mapping[str, Any] | None) -> frozenset[str]:
    """The capabilities of the task ``task`` names: a name, or a run's task config.

    Empty for a task that is not registered (or cannot be loaded here), so a tool asked
    about a run of such a task says it cannot, instead of failing.
    """
    name = task.get("name") if isinstance(task, Mapping) else task
    if not isinstance(name, str):
        return frozenset()
    try:
        return task_spec(name).capabilities
    except (ValueError, ImportError, TypeError):
        return frozenset()


def make(name: str, **params: Any) -> Task:
    """The task registered under ``name`` (or an alias), made with ``params``.

    ``make(**task.config())`` makes the same task again: ``config()`` records the name
    and the parameters.

    Parameters
    ----------
    name : str
        A registered name or alias (:func:`available_tasks`).
    **params
        The task's parameters (:meth:`TaskSpec.parameters`); those left out take
        their defaults.

    Raises
    ------
    ValueError
        Unknown ``name`` (the message lists the registered tasks), or a bad parameter
        value (raised by the task, naming it).
    TypeError
        An unknown or missing parameter (the message lists the task's parameters), or a
        value of the wrong type.
    """
    return task_spec(name).make(**params)


def from_config(config: Mapping[str, Any]) -> Task:
    """A run's task, rebuilt from what its ``config.json`` recorded (``config["task"]``).

    The task's ``name`` selects the registered entry point. A Task class that defines a
    ``from_config(config)`` classmethod rebuilds itself with it (the robot task reads
    qdmod 0.1's configs that way); otherwise the other entries are the parameters of
    :func:`make`.

    Raises
    ------
    TypeError
        ``config`` is not a mapping with a string ``name``, or a parameter is unknown.
    ValueError
        The name is not registered, or a recorded value is invalid.
    """
    if not isinstance(config, Mapping) or not isinstance(config.get("name"), str):
        raise TypeError(f"a task config must be a mapping with a 'name', got {config!r}")
    spec = task_spec(config["name"])
    factory = spec.load()
    rebuild = getattr(factory, "from_config", None) if isinstance(factory, type) else None
    if rebuild is None:
        return spec.make(**{k: v for k, v in config.items() if k != "name"})
    task = rebuild(dict(config))
    if not isinstance(task, Task):
        raise TypeError(f"task {spec.name!r}: {factory.__name__}.from_config returned a "
                        f"{type(task).__name__}, not a qdmod.Task")
    return task
