"""How the core uses the machine's cores: one BLAS thread, and calls run in forked processes.

The identification and the synthesis are Python around small matrices: threads would not run
two of them side by side, and a spawned process would first import and rebuild what a forked one
inherits (the model, the data). Where fork is not available the callers run everything here.
"""

import functools
import multiprocessing
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any, ParamSpec, TypeVar

Arguments = ParamSpec('Arguments')
Result = TypeVar('Result')


def one_blas_thread(function: Callable[Arguments, Result]) -> Callable[Arguments, Result]:
    """Run ``function`` with BLAS limited to one thread (also in the processes it forks).

    The core's matrices are small (5 to 15 states, batches of tens): a thread pool costs more
    than it saves there, and two processes side by side with a pool each oversubscribe a small
    machine. The results then also stop depending on the machine's cores: a threaded product
    adds in another order, and the identification's path follows such differences.
    """

    @functools.wraps(function)
    def limited(*args: Arguments.args, **kwargs: Arguments.kwargs) -> Result:
        # Here, not at import: the command line starts without them. The limit reaches the
        # libraries loaded when it is set, and scipy loads its own BLAS with scipy.linalg.
        import scipy.linalg  # noqa: F401
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1, user_api='blas'):
            return function(*args, **kwargs)

    return limited


def can_fork() -> bool:
    """Whether this process may fork helpers: the platform forks, and it is no pool's worker.

    A daemonic process may have no children, and its pool is using the cores already.
    """
    return ('fork' in multiprocessing.get_all_start_methods()
            and not multiprocessing.current_process().daemon)


class Parent:
    """The caller of a forked call, as the call sees it: its messages, and its help once it waits.

    A caller that made the call with ``serve`` and now waits in :meth:`ForkedCall.result` has
    nothing else to do: the call may hand it part of its work with :meth:`request`, go on with
    its own part, and take the caller's with :meth:`answer`. While both work, :meth:`exchange`
    trades values between them in step.
    """

    def __init__(self, connection: Connection) -> None:
        self._connection = connection
        self._helping = False

    def tell(self, message: Any) -> None:
        """Send ``message`` to the caller (e.g. progress), taken there on its way to the result."""
        self._connection.send(('message', message))

    def helping(self) -> bool:
        """Whether the caller now waits for the result and takes requests (it then stays so)."""
        if not self._helping and self._connection.poll():
            self._expect('helping')
            self._helping = True
        return self._helping

    def request(self, payload: Any) -> None:
        """Have the waiting caller run ``serve(payload, exchange)``; :meth:`answer` takes it."""
        self._connection.send(('request', payload))

    def exchange(self, value: Any) -> Any:
        """Send ``value`` to the request being served and return the value it sends."""
        self._connection.send(('exchange', value))
        return self._expect('exchange')

    def answer(self) -> Any:
        """Wait for what ``serve`` returned for the last request."""
        return self._expect('answer')

    def _expect(self, kind: str) -> Any:
        received, payload = self._connection.recv()
        if received != kind:
            raise RuntimeError(f'a forked call expected {kind!r}, got {received!r}')
        return payload


class ForkedCall:
    """``function(parent, *args)`` run in a forked process; its result, or its error, taken here.

    ``parent`` is the :class:`Parent` the call reaches this process through: its messages (e.g.
    progress), taken here with :meth:`poll` or :meth:`result`, and, with ``serve``, the requests
    that :meth:`result` serves while it waits. Use it as a context manager: leaving it ends the
    process if its result was not wanted.
    """

    def __init__(
        self, function: Callable[..., Any], *args: Any,
        serve: Callable[[Any, Callable[[Any], Any]], Any] | None = None,
    ) -> None:
        context = multiprocessing.get_context('fork')
        self._connection, child = context.Pipe()
        self._process = context.Process(target=_run, args=(function, args, child))
        self._process.start()
        child.close()
        self._serve = serve
        self._on_message: Callable[[Any], None] | None = None
        self._helping = False  # told the call that this process now takes its requests
        self._done = False
        self._result: Any = None

    def _receive(self) -> tuple[str, Any]:
        """Return the call's next message; raise the call's error."""
        try:
            kind, payload = self._connection.recv()
        except EOFError:
            raise RuntimeError('a forked process ended without its result') from None
        if kind == 'error':
            raise payload
        return kind, payload

    def _told(self, payload: Any) -> None:
        if self._on_message is not None:
            self._on_message(payload)

    def _take(self) -> None:
        """Take one message: progress, a request to serve, or the result."""
        kind, payload = self._receive()
        if kind == 'message':
            self._told(payload)
        elif kind == 'request':
            self._send(('answer', self._serve(payload, self._exchange)))
        elif kind == 'result':
            self._done, self._result = True, payload
        else:
            raise RuntimeError(f'a forked call sent {kind!r} where no request was served')

    def _send(self, message: tuple[str, Any]) -> None:
        try:
            self._connection.send(message)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the call has ended: the next receive gives its result, its error or its end

    def _exchange(self, value: Any) -> Any:
        self._send(('exchange', value))
        while True:
            kind, payload = self._receive()
            if kind == 'exchange':
                return payload
            if kind != 'message':
                raise RuntimeError(f'a forked call sent {kind!r} in the middle of an exchange')
            self._told(payload)

    def poll(self, on_message: Callable[[Any], None] | None = None) -> bool:
        """Take the messages sent so far, without waiting; return whether the result is in."""
        self._on_message = on_message
        while not self._done and self._connection.poll():
            self._take()
        return self._done

    def result(self, on_message: Callable[[Any], None] | None = None) -> Any:
        """Wait for the result, taking the messages and serving the requests on the way.

        Raise the call's error.
        """
        self._on_message = on_message
        if self._serve is not None and not self._done and not self._helping:
            self._send(('helping', None))
            self._helping = True
        while not self._done:
            self._take()
        return self._result

    def close(self) -> None:
        """End the process (at once if it is still working) and free its pipe."""
        self._connection.close()
        if self._process.is_alive():
            self._process.terminate()
        self._process.join()

    def __enter__(self) -> 'ForkedCall':
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


def _run(function: Callable[..., Any], args: tuple, connection: Connection) -> None:
    """In the forked process: run the call, sending its messages, then its result or error."""
    try:
        connection.send(('result', function(Parent(connection), *args)))
    except BaseException as error:  # raised in the caller, as if the call had run there
        connection.send(('error', error))
    finally:
        connection.close()
