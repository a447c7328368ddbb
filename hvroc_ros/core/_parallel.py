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


class ForkedCall:
    """``function(tell, *args)`` run in a forked process; its result, or its error, taken here.

    ``tell(message)`` sends a message to this process on the way (e.g. progress); the caller
    takes the messages with :meth:`poll` or :meth:`result`. Use it as a context manager: leaving
    it ends the process if its result was not wanted.
    """

    def __init__(self, function: Callable[..., Any], *args: Any) -> None:
        context = multiprocessing.get_context('fork')
        self._receiver, sender = context.Pipe(duplex=False)
        self._process = context.Process(target=_run, args=(function, args, sender))
        self._process.start()
        sender.close()
        self._done = False
        self._result: Any = None

    def _take(self, on_message: Callable[[Any], None] | None) -> None:
        try:
            kind, payload = self._receiver.recv()
        except EOFError:
            raise RuntimeError('a forked process ended without its result') from None
        if kind == 'error':
            raise payload
        if kind == 'message':
            if on_message is not None:
                on_message(payload)
        else:
            self._done, self._result = True, payload

    def poll(self, on_message: Callable[[Any], None] | None = None) -> bool:
        """Take the messages sent so far, without waiting; return whether the result is in."""
        while not self._done and self._receiver.poll():
            self._take(on_message)
        return self._done

    def result(self, on_message: Callable[[Any], None] | None = None) -> Any:
        """Wait for the result, taking the messages on the way; raise the call's error."""
        while not self._done:
            self._take(on_message)
        return self._result

    def close(self) -> None:
        """End the process (at once if it is still working) and free its pipe."""
        self._receiver.close()
        if self._process.is_alive():
            self._process.terminate()
        self._process.join()

    def __enter__(self) -> 'ForkedCall':
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


def _run(function: Callable[..., Any], args: tuple, sender: Connection) -> None:
    """In the forked process: run the call, sending its messages, then its result or error."""
    try:
        sender.send(('result', function(lambda message: sender.send(('message', message)),
                                        *args)))
    except BaseException as error:  # raised in the caller, as if the call had run there
        sender.send(('error', error))
    finally:
        sender.close()
