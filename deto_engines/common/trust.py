"""What deto-engines trusts: input files are data, and are checked here before anything reads them.

Case files, studies, DETO decks, particle files, chi maps, start designs and checkpoints may be
written by anyone (docs/trust.md). So every file they name is resolved, must be a regular file
of bounded size (no FIFO, device or symlink loop), and files an engine opens are ones the project
wrote in a folder it made. Text that reaches an engine's command language passes `engine_text`;
a folder name made from input passes `folder_name`. Every refusal is a CaseError naming the
file, the key and what was expected (exit status 2 at the command line).
"""
import math
import os
import re
import stat
from pathlib import Path

from .errors import CaseError, DetoError

MAX_INPUT_BYTES = 10_000_000          # a case, study, deck or particle file beyond this is not one
MAX_ARRAY_VALUES = 100_000_000        # a design or checkpoint array (~0.8 GB of float64)
#: suffixes through which LAMMPS (and LIGGGHTS) open a file with popen("gzip -c -d ...") & co.
COMPRESSED = (".gz", ".bz2", ".xz", ".zst", ".lzma", ".lz4", ".z")
#: characters with a meaning to a shell or to an engine's command parser (quotes, variables,
#: comments, continuation)
_UNSAFE = re.compile(r"""["'`$#;|&<>\\{}\n\r\t\x00]""")
_UNSAFE_FORMULA = re.compile(r"""["'`#;\\{}\n\r\t\x00]|\$(?!\()""")   # && || and $(...) allowed


def resolved(path, source, key, expected):
    """Path `path`, symlinks followed, or a CaseError (a symlink loop, a bad name)."""
    try:
        return Path(path).resolve(strict=False)
    except (OSError, RuntimeError, ValueError) as e:
        raise CaseError(source, key, expected, f"{path} ({e})") from None


def input_file(path, source, key, expected="an existing file"):
    """`path` resolved, an existing regular file of at most MAX_INPUT_BYTES."""
    real = resolved(path, source, key, expected)
    try:
        info = os.stat(real)
    except OSError as e:
        raise CaseError(source, key, expected, f"{path} ({e.strerror or e})") from None
    if not stat.S_ISREG(info.st_mode):
        raise CaseError(source, key, f"{expected} (a regular file, not a FIFO, device or "
                        "folder)", str(path))
    if info.st_size > MAX_INPUT_BYTES:
        raise CaseError(source, key, f"{expected} of at most {MAX_INPUT_BYTES:,} bytes",
                        f"{info.st_size:,} bytes")
    return real


def read_input(path, source=None, key="(file)", expected="a readable file"):
    """The bytes of an input file: a regular file (opened without blocking, so a FIFO is
    refused rather than waited on) of at most MAX_INPUT_BYTES."""
    source = path if source is None else source
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as e:
        raise CaseError(source, key, expected, f"{path} ({e.strerror or e})") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise CaseError(source, key, f"{expected} (a regular file, not a FIFO, device or "
                        "folder)", str(path))
    with os.fdopen(fd, "rb") as fh:
        data = fh.read(MAX_INPUT_BYTES + 1)
    if len(data) > MAX_INPUT_BYTES:
        raise CaseError(source, key, f"{expected} of at most {MAX_INPUT_BYTES:,} bytes",
                        f"more than {MAX_INPUT_BYTES:,} bytes")
    return data


def inside(path, folder):
    """Whether `path` (resolved) lies in `folder` (resolved) or is it."""
    try:
        Path(path).resolve().relative_to(Path(folder).resolve())
        return True
    except (ValueError, OSError, RuntimeError):
        return False


def beside(path, folder, source, key, expected):
    """Input file `path` (relative to `folder`) resolved, inside `folder` and a regular file."""
    if not isinstance(path, str) or not path or "\x00" in path:
        raise CaseError(source, key, expected, path)
    real = input_file(Path(folder) / path, source, key, expected)
    if not inside(real, folder):
        raise CaseError(source, key, f"{expected} inside {Path(folder).resolve()}", path)
    return real


def folder_in(value, folder, source, key):
    """An output folder an input names (e.g. engine.options.keep_directory): a path string that
    resolves inside `folder`, the run's output folder."""
    expected = (f"a folder inside the output folder {Path(folder).resolve()} (elsewhere only "
                "with deto --allow-engine-programs)")
    if not isinstance(value, str) or not value or "\x00" in value:
        raise CaseError(source, key, expected, value)
    if not inside(resolved(value, source, key, expected), folder):
        raise CaseError(source, key, expected, value)
    return Path(value)


def output_folder(value, source, key):
    """The output folder a case or study file names: a relative path of printable names that
    stays inside the working directory (no '..', no absolute path), so that a file from a
    stranger cannot write over someone else's results; a place elsewhere is given on the
    command line (--out) or from Python, which are the user's own."""
    expected = ("a relative folder inside the working directory, without '..' (give another "
                "place with --out)")
    if not isinstance(value, str) or not value.strip() or len(value) > 1000 or \
            any(not c.isprintable() for c in value):
        raise CaseError(source, key, expected, value)
    path = Path(value)
    if path.is_absolute() or ".." in path.parts or not inside(path, "."):
        raise CaseError(source, key, expected, value)
    return path


def refuse_links(folder):
    """An output folder that holds a symbolic link (e.g. one unpacked from an archive) would
    make a run write through it, outside the folder: refused, naming the link."""
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            link = os.path.join(root, name)
            if os.path.islink(link):
                raise DetoError(f"{link}: a symbolic link in the output folder {folder}: deto "
                                "writes only regular files there (remove it or use another "
                                "output folder)")


def engine_path(path, source, key):
    """A file an engine command will open by name: no compression suffix anywhere in it (LAMMPS
    opens those through a shell pipe) and no character a command parser or shell reads."""
    text = str(path)
    lowered = text.lower()
    if _UNSAFE.search(text) or " " in text or any(
            s in lowered for s in (c + "/" for c in COMPRESSED)) or \
            lowered.endswith(COMPRESSED):
        raise CaseError(source, key, "a plain file name (no quotes, spaces, $, #, ;, |, "
                        f"backquotes or compression suffixes {', '.join(COMPRESSED)})", text)
    return path


def unsafe_text(text, formula=False):
    """The first character of `text` an engine's command parser or a shell would read (None:
    none). formula=True allows && || and immediate $(...) expressions, which LAMMPS
    evaluates as formulas."""
    found = (_UNSAFE_FORMULA if formula else _UNSAFE).search(text)
    if found:
        return found.group(0)
    return next((c for c in text if not c.isprintable()), None)   # \v, \f, U+2028, ...


def engine_text(text, source, key, formula=False):
    """Text run as part of an engine command: one line, no quotes, comments, variable
    substitution or shell characters (unsafe_text)."""
    bad = unsafe_text(text, formula) if isinstance(text, str) else text
    if bad is not None:
        what = "an engine formula" if formula else "engine command words"
        raise CaseError(source, key, f"{what} on one line without quotes, #, ;, backquotes, "
                        "braces or $-substitutions" + ("" if formula else ", |, &, <, >"), bad)
    return text


def cores():
    """The cores this process may run on (its CPU affinity where the system tells it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def max_workers():
    """The most worker processes a case or command line may ask for: 4 per core."""
    return 4 * cores()


def checked_number(source, key, word, lo=None, hi=None, integer=False):
    """A number read from an input's text: finite, in [lo, hi], whole if asked, or a CaseError
    naming the file and the key (a deck's line)."""
    try:
        value = int(word) if integer else float(word)
    except (TypeError, ValueError):
        value = None
    if value is None or not math.isfinite(value) or (lo is not None and value < lo) or \
            (hi is not None and value > hi):
        kind = "a whole number" if integer else "a finite number"
        bounds = f" in [{lo}, {hi}]" if lo is not None or hi is not None else ""
        raise CaseError(source, key, kind + bounds, word)
    return value


_SLUG = re.compile(r"[^A-Za-z0-9_.=+-]+")


def folder_name(label):
    """A folder name made from `label`: letters, digits and _ . = + - only, never '.' or '..'
    or empty, at most 100 characters."""
    name = _SLUG.sub("_", str(label)).strip("_.")[:100]
    return name or "_"
