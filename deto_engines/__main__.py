"""The `deto` executable (and `python -m deto_engines`).

SIGTERM, what `timeout` and batch schedulers send, must end a run as Ctrl-C does (exit 130,
the checkpoint kept, engines closed) from the first instant to the last. So the handler is set
here, before the command line's heavy imports (numpy, scipy, engines: about a second), and a
signal that lands during those imports or while the process winds down is answered here too.
"""
import signal
import sys


def _terminate(signum, frame):
    raise KeyboardInterrupt


def main(argv=None):
    signal.signal(signal.SIGTERM, _terminate)
    try:
        from .apps.cli import main as run_command
        return run_command(argv)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
