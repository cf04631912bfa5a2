"""Text files from users (particle files, start designs), gzipped or not, read within a limit:
a compressed file is unpacked no further than the limit, so a small file cannot fill memory."""
import gzip
import zlib

MAX_CHARACTERS = 400_000_000       # a particle file's or a dump's text (gzipped ones unpacked)


def read_text(path, limit=None):
    """The text of `path` (through gzip if its name ends in .gz); ValueError if it is not
    readable text or holds more than `limit` (default MAX_CHARACTERS) characters."""
    limit = MAX_CHARACTERS if limit is None else limit
    try:
        with (gzip.open if str(path).endswith(".gz") else open)(path, "rt", newline="") as fh:
            text = fh.read(limit + 1)
    except (EOFError, zlib.error, gzip.BadGzipFile, UnicodeDecodeError) as e:
        raise ValueError(f"not a readable (gzipped) text file: {e}") from None
    if len(text) > limit:
        raise ValueError(f"more than {limit:,} characters")
    return text
