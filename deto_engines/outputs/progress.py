"""What a running optimisation shows on stderr: an observer of the Optimiser.

On a terminal, a bar; anywhere else (batch jobs, logs, CI) a plain line per iteration, at most
one every PLAIN_EVERY seconds, so that a log shows the run's state without a flood. Phases are
named (set-up, iterations, 0-1 evaluation, writing) because a run's set-up and tail can take
as long as its iterations on large 3D lattices. The bar's end is where the stop rule will
likely stop the run, not the iteration limit: a run stopped by its change tolerance after 40 of
300 allowed iterations should not promise 20 minutes more.
"""
import math
import sys
import time

PLAIN_EVERY = 10.0        # seconds between plain progress lines (the last is always shown)


def likely_last_iteration(history, settings, max_iterations):
    """The iteration the change rule will likely stop at: the design change has fallen
    geometrically over the last few steps and is extrapolated to the tolerance; the iteration
    limit when it has not (OC at its move limit) or the rule is off."""
    last = len(history) - 1
    steps = [r["next_change"] for r in history[-6:] if r.get("next_change", 0) > 0]
    if "change" not in settings.stop or len(steps) < 3 or steps[-1] >= steps[0]:
        return max_iterations
    rate = (steps[-1] / steps[0]) ** (1.0 / (len(steps) - 1))
    if steps[-1] <= settings.tolerance:
        return min(max_iterations, last + 1)
    more = math.ceil(math.log(settings.tolerance / steps[-1]) / math.log(rate))
    return min(max_iterations, last + 1 + more)


class Progress:
    """The Optimiser's observer that reports on `stream`; `settings` (the case's optimiser
    settings) give the stop rule that the bar's end is estimated from."""

    def __init__(self, name, settings, stream=None, terminal=None):
        self.name, self.settings, self.stream = name, settings, stream or sys.stderr
        self.terminal = self.stream.isatty() if terminal is None else terminal
        self.bar, self.history, self.last_line = None, [], -PLAIN_EVERY

    def say(self, text):
        """A phase or a message, on its own line (above the bar on a terminal)."""
        line = f"{self.name}: {text}"
        if self.bar is not None:
            self.bar.write(line, file=self.stream)
        else:
            print(line, file=self.stream, flush=True)

    def on_start(self, model, history, max_iterations):
        self.history, self.max_iterations = list(history), max_iterations
        self.say(f"iterations (at most {max_iterations}"
                 + (f", resumed after {len(history)}" if history else "") + ")")
        if self.terminal:
            from tqdm import tqdm
            self.bar = tqdm(total=max_iterations + 1, initial=len(history), unit="it",
                            desc=model.name, file=self.stream, mininterval=0.5)

    def on_iteration(self, it, chi, evaluation, row):
        self.history.append(row)
        end = likely_last_iteration(self.history, self.settings, self.max_iterations)
        if self.bar is not None:
            self.bar.total = end + 1
            self.bar.set_postfix(J=f"{row['objective']:.5g}", change=f"{row['change']:.3g}",
                                 refresh=False)
            self.bar.update(1)
            return
        now = time.monotonic()
        if now - self.last_line >= PLAIN_EVERY:
            self.last_line = now
            change = "-" if math.isnan(row["change"]) else f"{row['change']:.3g}"
            self.say(f"iteration {it} (likely end {end}): J {row['objective']:.6g}, volume "
                     f"fraction {row['volume_fraction']:.4f}, change {change}, "
                     f"{row['seconds']:.2f} s")

    def on_phase(self, name):
        if name == "writing results" and self.bar is not None:
            self.close()
        self.say(name)

    def on_finish(self, result):
        self.close()
        self.say(f"done: {result.iterations} iterations, stopped by {result.stopped_by}, "
                 f"J {result.final_objective:.6g}, {result.wall_seconds:.1f} s")

    def close(self):
        """Ends the bar (also on an interrupt, so that it is not drawn again afterwards)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None
