"""C pieces more than one unit uses (the counters' two's complement, the DAC's code); each
expects MASK, HALF, LSB, ZERO_CODE and MAX_CODE defined before it."""

from __future__ import annotations

CODE_DEFINES = """\
#define MASK ((((uint64_t)1) << $bits) - 1)
#define HALF (((uint64_t)1) << ($bits - 1))
#define LSB $lsb
#define ZERO_CODE $zero_code
#define MAX_CODE $max_code"""

TO_SIGNED = """\
/* two's complement reading of a counter register (brahma.io.counter.to_signed) */
static int64_t to_signed(uint64_t r)
{
    r &= MASK;
    return r >= HALF ? (int64_t)r - (int64_t)(MASK + 1) : (int64_t)r;
}
"""

VOLTS_TO_CODE = """\
/* nearest code, ties to even, clamped (BipolarConverter.volts_to_code); finite volts */
static int64_t volts_to_code(double volts)
{
    double q = rint(volts / LSB) + ZERO_CODE;
    q = q < 0.0 ? 0.0 : q > MAX_CODE ? MAX_CODE : q;
    return (int64_t)q;
}
"""

UNWRAP = """\
/* CountsUnwrapper: reset on the first reading, then add the shortest signed step */
static void unwrap(const int64_t *counts, int n, int first, uint64_t *last, int64_t *total)
{
    int i;
    for (i = 0; i < n; ++i) {
        uint64_t reg = (uint64_t)counts[i] & MASK;
        if (first) {
            last[i] = reg;
            total[i] = to_signed(reg);
        }
        total[i] += to_signed(reg - last[i]);
        last[i] = reg;
    }
}
"""


def code_defines(bits: int, converter_bits: int, full_scale: float) -> dict[str, object]:
    """The substitutions of CODE_DEFINES for `bits`-bit counters and a bipolar converter."""
    from brahma.codegen.unit import c_double

    return dict(bits=bits, lsb=c_double(2.0 * full_scale / (1 << converter_bits)),
                zero_code=1 << (converter_bits - 1), max_code=(1 << converter_bits) - 1)
