/* harness.h - the differential harness's sizes (tools/pic/harness/harness.c; read by
 * binding/pic.py's RAM map from here, so they are defines of a header). */
#ifndef HARNESS_H
#define HARNESS_H

#define HX_RX_BYTES 16u   /* received UART bytes held for the host, emptied after each command */
#define HX_PINS 10u       /* fast ticks per HX_STEP command at most */

#endif
