"""Generated C99 for the blocks of the loop (issue 13; the Real-Time Workshop role, spec §0, §6).

Each generator returns a `CUnit` (header, source, and the declarations cffi reads) shaped like
Real-Time Workshop's output: a model struct holding parameters, states and signals; one step
function per rate; an init and a terminate; no allocation and no global state; parameters in two
buffers, the back one written by the caller and switched in at the next tick boundary.

    plant_c.plant_unit            the finger plant: closed-form rigid-body terms (Appendix A,
                                  theta3..theta6 of each finger, or theta4..6 with theta3
                                  locked) with the drives' affine part and the loop's integrator
    servo_c.servo_unit            the servo node: integral action, saturation, anti-windup
                                  (Eq. 4.4-4.7)
    appendix_c_c.appendix_c_unit  the thesis's single-motor servo (Appendix C)
    reference_c.reference_unit    the reference generator (Eq. 4.17 step, pulse, half-wave sine)
    boards_c.boards_unit          the IP220 DAC, IP320 ADC and IP-Quadrature counters (§5.3.5)
    build.load                    compile with the system C compiler (cached), load with cffi
    runtime.Model                 the loaded model struct with NumPy views of its arrays

See docs/codegen.md.
"""
