/* startup.c - the reset path: SDCC's reset vector jumps to __sdcc_gsinit_startup.
 *
 * libsdcc's version copies initialised static data from a ROM table first, at a cost of 13
 * bytes of RAM and ~160 words the firmware cannot spare. The firmware has no initialised
 * static data (every module sets its state in its *_reset function, called by app_init), so
 * this version only jumps to main. tools/pic/resources.py fails the build if an initialised
 * (idata) section ever appears, since it would then be left uninitialised. */

void _sdcc_gsinit_startup(void) __naked
{
    __asm
        EXTERN _main
        PAGESEL _main
        GOTO _main
    __endasm;
}
