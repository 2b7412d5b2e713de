"""The compiled decoder of clean frames (numba), the fast path of `fapstream._engine`.

`decode_run` decodes frame after frame, straight from the file's bytes, for as long as each frame
is one the line decoder would decode without a word: a mask line of 0/1 flags, a value line of
whole numbers that fit, the next frame number, and only the line ends and separators already
reported. At anything else it stops before that frame's mask line and the line decoder takes over,
so the two give the same frames, the same problems and the same `Variant` by construction.

This module imports numba; `_engine` loads it only for inputs large enough to be worth it.
"""

from __future__ import annotations

import numba
import numpy as np

from fapstream.tables import MAX_BLEND, MAX_EXPRESSION, MAX_INTENSITY, MAX_VISEME, NUM_FAPS

# The decoder's state, passed in and out as an int64 array (see `_engine`).
LINE = 0  # the number of the last line decoded
LAYOUT = 1  # FAP 1/FAP 2 layout: -1 not decided yet, 0 standard (4/6 values), 1 compact (1/1)
HAS_PREVIOUS = 2  # whether a frame has been decoded
PREVIOUS = 3  # its frame number
OPTIONS = 4  # the bits below
STATE_SIZE = 5

# What the line decoder has reported already, so that more of it needs no word (and what to do).
CRLF_SEEN = 1
CR_SEEN = 2
TABS_SEEN = 4
FLAGS_69_SEEN = 8
SCALE_V20 = 16

# Why `decode_run` returned.
AT_END = 0  # the input is used up
STOPPED = 1  # the next frame is the line decoder's
FULL = 2  # the output arrays are full

_LF, _CR, _SPACE, _TAB = 10, 13, 32, 9
_ZERO, _ONE, _NINE, _PLUS, _MINUS = 48, 49, 57, 43, 45
# 18 digits always fit in int64; a longer number goes to the line decoder, which knows the limits.
_MAX_DIGITS = 18
# The most numbers a value line can hold: frame number, 4 + 6 high-level values, 66 low-level ones.
_MAX_TOKENS = 1 + 4 + 6 + NUM_FAPS - 2
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1
_EXPRESSION_TOPS = (MAX_EXPRESSION, MAX_INTENSITY, MAX_EXPRESSION, MAX_INTENSITY, 1, 1)

_compiled = numba.njit(cache=True, nogil=True)


@_compiled
def _blank(byte, options):
    return byte == _SPACE or (byte == _TAB and options & TABS_SEEN != 0)


@_compiled
def _ends_token(byte, options):
    return byte in (_SPACE, _LF, _CR) or (byte == _TAB and options & TABS_SEEN != 0)


@_compiled
def _line_end(buf, i, end, options):
    """Where the line that ends at ``i`` (a CR or LF) is followed, or -1 if its end is news."""
    if buf[i] == _LF:
        return i + 1
    if i + 1 < end and buf[i + 1] == _LF:
        return i + 2 if options & CRLF_SEEN else -1
    return i + 1 if options & CR_SEEN else -1


# The scanners below may read on without checking ``end``: the range they are given ends with a
# line end, at which every one of their loops stops.


@_compiled
def _mask_line(buf, i, end, options, flags):
    """Parse a mask line at ``i`` into ``flags``: (where its line end is, flag count), or (-1, 0)."""
    count = 0
    while True:
        while _blank(buf[i], options):
            i += 1
        byte = buf[i]
        if byte in (_LF, _CR):
            return i, count
        if (byte != _ZERO and byte != _ONE) or count == NUM_FAPS + 1:
            return -1, 0
        if not _ends_token(buf[i + 1], options):
            return -1, 0  # a token such as "01" or "1x"
        flags[count] = byte == _ONE
        count += 1
        i += 1


@_compiled
def _same_line(buf, at, previous, length):
    """Whether the ``length`` bytes at ``at`` are those at ``previous``."""
    k = 0
    while k < length and buf[at + k] == buf[previous + k]:
        k += 1
    return k == length


@_compiled
def _digit(byte):
    """The digit a byte stands for, or a number outside 0..9."""
    return np.int64(byte) - _ZERO


@_compiled
def _value_line(buf, i, options, numbers):
    """Parse a value line at ``i`` into ``numbers``: (where its line end is, count), or (-1, 0)."""
    count = 0
    while True:
        byte = buf[i]
        while _blank(byte, options):
            i += 1
            byte = buf[i]
        if byte in (_LF, _CR):
            return i, count
        negative = byte == _MINUS
        i += (byte == _MINUS) | (byte == _PLUS)  # no branch: signs come at random
        start = i
        value = np.int64(0)
        digit = _digit(buf[i])
        while np.uint64(digit) < 10:
            value = value * 10 + digit
            i += 1
            digit = _digit(buf[i])
        if i == start or count == _MAX_TOKENS or not _ends_token(buf[i], options):
            return -1, 0  # a lone sign, "1.5", "12a", "1-2": the line decoder says what it is
        if i - start > _MAX_DIGITS and _significant_digits(buf, start, i) > _MAX_DIGITS:
            return -1, 0
        numbers[count] = -value if negative else value
        count += 1


@_compiled
def _significant_digits(buf, start, stop):
    while start < stop and buf[start] == _ZERO:
        start += 1
    return stop - start


@_compiled
def _in_range(value, top):
    return 0 <= value <= top


@_compiled
def _viseme(numbers, at, layout, out):
    """FAP 1 from 4 values or one (see `_lines.viseme_record`) into ``out``; False if out of range.

    Checked in int64 before it is stored, so that int32 cannot wrap a huge value into range."""
    if layout == 0:
        select1, select2, blend, define = (
            numbers[at],
            numbers[at + 1],
            numbers[at + 2],
            numbers[at + 3],
        )
    else:
        code = numbers[at]
        if code >= 100000:  # Xface's pre-encoded viseme
            rest = code - 101010
            select1, select2, blend, define = rest // 10000, (rest % 10000) // 100, rest % 100, 0
        else:
            select1, select2, blend, define = code, 0, MAX_BLEND, 0
    if not (
        _in_range(select1, MAX_VISEME)
        and _in_range(select2, MAX_VISEME)
        and _in_range(blend, MAX_BLEND)
        and _in_range(define, 1)
    ):
        return False
    out[0], out[1], out[2], out[3] = select1, select2, blend, define
    return True


@_compiled
def _expression(numbers, at, layout, out):
    """FAP 2 from 6 values or one (see `_lines.expression_record`) into ``out``; False if out of
    range (checked before it is stored, as for `_viseme`)."""
    if layout == 0:
        for k in range(6):
            if not _in_range(numbers[at + k], _EXPRESSION_TOPS[k]):
                return False
        for k in range(6):
            out[k] = numbers[at + k]
        return True
    code = numbers[at]
    if not _in_range(code, MAX_EXPRESSION):
        return False
    out[:] = 0
    out[0] = code
    out[1] = MAX_INTENSITY if code else 0
    return True


@_compiled
def _scale_v20(value):
    """``value / 20`` rounded half to even, as `_lines.scale_v20`."""
    quotient = value // 20
    remainder = value - quotient * 20
    if remainder > 10 or (remainder == 10 and quotient % 2 == 1):
        quotient += 1
    return quotient


@_compiled
def decode_run(buf, pos, end, state, row, numbers, lines, mask, values, viseme, expression):
    """Decode frames from ``buf[pos:end]`` into the output arrays from ``row`` on.

    ``buf[end - 1]`` must be a line end. Returns (rows filled up to, position reached, why it
    returned: AT_END, STOPPED or FULL). ``state`` is read and updated (line number, previous frame).
    A row may be written to and not used; only rows below the one returned are handed out.
    """
    options, layout = state[OPTIONS], state[LAYOUT]
    has_previous, previous, line = state[HAS_PREVIOUS], state[PREVIOUS], state[LINE]
    width_viseme = 4 if layout == 0 else 1
    width_expression = 6 if layout == 0 else 1
    tokens = np.zeros(_MAX_TOKENS, np.int64)
    # The last mask line parsed: real files repeat one, which is then compared, not parsed again.
    flags = np.zeros(NUM_FAPS + 1, np.bool_)
    columns = np.zeros(NUM_FAPS, np.int64)  # its low-level FAPs
    mask_at, mask_length, count, low = 0, 0, 0, 0
    why = AT_END
    while pos < end:
        if row >= numbers.shape[0]:
            why = FULL
            break
        why = STOPPED
        if (
            mask_length
            and pos + mask_length < end
            and buf[pos + mask_length] in (_LF, _CR)
            and _same_line(buf, pos, mask_at, mask_length)
        ):
            mask_end = pos + mask_length
        else:
            mask_end, count = _mask_line(buf, pos, end, options, flags)
            if mask_end < 0:
                mask_length = 0
                break
            mask_at, mask_length, low = pos, mask_end - pos, 0
            for k in range(2, NUM_FAPS):
                if flags[k]:
                    columns[low] = k
                    low += 1
        after_mask = _line_end(buf, mask_end, end, options)
        if after_mask < 0:
            break
        if count != NUM_FAPS and not (count == NUM_FAPS + 1 and options & FLAGS_69_SEEN):
            break
        if count == NUM_FAPS + 1 and flags[NUM_FAPS]:
            break  # the line decoder warns of it
        values_end, found = _value_line(buf, after_mask, options, tokens)
        if values_end < 0:
            break
        after_values = _line_end(buf, values_end, end, options)
        if after_values < 0:
            break
        has_viseme, has_expression = flags[0], flags[1]
        if (has_viseme or has_expression) and layout < 0:
            break  # the line decoder decides the layout
        if found != 1 + low + width_viseme * has_viseme + width_expression * has_expression:
            break
        number = tokens[0]
        # Frames numbered 0, 1, 2, ...: anything else is a deviation or an error to report.
        if number != (previous + 1 if has_previous else 0):
            break
        at = 1
        viseme[row, :] = 0
        expression[row, :] = 0
        if has_viseme:
            if not _viseme(tokens, at, layout, viseme[row]):
                break
            at += width_viseme
        if has_expression:
            if not _expression(tokens, at, layout, expression[row]):
                break
            at += width_expression
        if not _low_level(tokens, at, columns, low, options & SCALE_V20, values[row]):
            break
        mask[row, :] = flags[:NUM_FAPS]
        numbers[row] = number
        lines[row] = line + 2
        line += 2
        previous, has_previous = number, 1
        row += 1
        pos = after_values
        why = AT_END
    state[LINE], state[HAS_PREVIOUS], state[PREVIOUS] = line, has_previous, previous
    return row, pos, why


@_compiled
def _low_level(tokens, at, columns, low, scale, out):
    """The low-level values into their columns of ``out``; False if one does not fit in 32 bits."""
    out[:] = 0
    for q in range(low):
        value = tokens[at + q]
        if scale:
            value = _scale_v20(value)
        if value < _INT32_MIN or value > _INT32_MAX:
            return False
        out[columns[q]] = value
    return True
