/* telemetry.c - payload assembly. Every store uses a constant index so SDCC addresses the
 * buffer directly; the CRC is left to the transmitter (uartq.c). Payload index k is frame
 * offset k + 3. */
#include "telemetry.h"
#include "controller.h"
#include "encoder.h"
#include "fwconfig.h"
#include "gyro.h"
#include "params.h"
#include "switches.h"
#include "uartq.h"
#include "valves.h"

static struct {
    uint8_t seq;
    uint8_t flags;   /* FLAG_UART_OVERFLOW once a frame was dropped; what others raised */
} tel;

void telemetry_reset(void)
{
    tel.seq = 0u;
    tel.flags = 0u;
}

#define P uartq_payload
/* little-endian 16-bit store at payload index k */
#define PUT16(k, w)                                \
    do {                                           \
        uint16_t w_ = (uint16_t)(w);               \
        P[k] = (uint8_t)w_;                        \
        P[(k) + 1u] = (uint8_t)(w_ >> 8);          \
    } while (0)

void telemetry_send(uint32_t tick_ms)
{
    uint8_t seq = tel.seq;
    tel.seq++;
    if (uartq_busy()) {
        tel.flags |= FLAG_UART_OVERFLOW;
        (void)gyro_take_mean_x16(); /* keep the average aligned to frame periods */
        return;
    }
    P[0] = TELEMETRY_FORMAT;
    P[1] = FW_VERSION_BYTE;
    P[2] = seq;
    P[3] = (uint8_t)tick_ms;
    P[4] = (uint8_t)(tick_ms >> 8);
    P[5] = (uint8_t)(tick_ms >> 16);
    P[6] = (uint8_t)(tick_ms >> 24);
    PUT16(7u, encoder_count(0u));
    PUT16(9u, encoder_count(1u));
    PUT16(11u, encoder_count(2u));
    PUT16(13u, encoder_count(3u));
    PUT16(15u, gyro_take_mean_x16());
    P[17] = switches_inputs_byte();
    P[18] = valves_byte();
    P[19] = controller_state();
    P[20] = controller_fault();
    PUT16(21u, controller_step_count());
    P[23] = encoder_errors(0u);
    P[24] = encoder_errors(1u);
    P[25] = encoder_errors(2u);
    P[26] = encoder_errors(3u);
    P[27] = valves_switch_ons(0u);
    P[28] = valves_switch_ons(1u);
    P[29] = valves_switch_ons(2u);
    P[30] = valves_switch_ons(3u);
    P[31] = (uint8_t)(params_flags() | tel.flags);
    uartq_send();
}

void telemetry_raise(uint8_t flag)
{
    tel.flags |= flag;
}

uint8_t telemetry_flags(void)
{
    return (uint8_t)(params_flags() | tel.flags);
}

uint8_t telemetry_ram_bytes(void)
{
    return (uint8_t)sizeof tel;
}
