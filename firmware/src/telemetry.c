/* telemetry.c - frame assembly. The CRC is updated as each byte is queued, so a frame costs
 * one pass over its 35 CRC'd bytes and no frame buffer in RAM. */
#include "telemetry.h"
#include "app.h"
#include "controller.h"
#include "crc16.h"
#include "encoder.h"
#include "fwconfig.h"
#include "gyro.h"
#include "uartq.h"

static struct {
    uint8_t seq;
    uint8_t overflowed;
    uint16_t crc;
} tel;

void telemetry_reset(void)
{
    tel.seq = 0u;
    tel.overflowed = 0u;
    tel.crc = CRC16_INIT;
}

static void put8(uint8_t b)
{
    tel.crc = crc16_update(tel.crc, b);
    uartq_push(b);
}

/* Little-endian, low byte first; a macro so the call depth stays at four below main. */
#define PUT16(w)                          \
    do {                                  \
        put8((uint8_t)(w));               \
        put8((uint8_t)((uint16_t)(w) >> 8)); \
    } while (0)

void telemetry_send(void)
{
    uint32_t t;
    uint16_t w;
    uint8_t i;
    uint8_t seq = tel.seq;
    tel.seq++;
    if (uartq_free() < TELEMETRY_FRAME_BYTES) {
        tel.overflowed = 1u;
        (void)gyro_take_mean_x16(); /* keep the average aligned to frame periods */
        return;
    }
    uartq_push(TELEMETRY_SYNC0);
    uartq_push(TELEMETRY_SYNC1);
    tel.crc = CRC16_INIT;
    put8(TELEMETRY_PAYLOAD_BYTES);
    put8(TELEMETRY_FORMAT);
    put8(FW_VERSION_BYTE);
    put8(seq);
    t = app_tick_ms();
    put8((uint8_t)t);
    put8((uint8_t)(t >> 8));
    put8((uint8_t)(t >> 16));
    put8((uint8_t)(t >> 24));
    for (i = 0u; i < ENCODER_COUNT; i++) {
        w = (uint16_t)encoder_count(i);
        PUT16(w);
    }
    w = gyro_take_mean_x16();
    PUT16(w);
    put8(app_inputs_byte());
    put8(app_valves());
    put8(controller_state());
    put8(controller_fault());
    w = controller_step_count();
    PUT16(w);
    for (i = 0u; i < ENCODER_COUNT; i++)
        put8(encoder_errors(i));
    for (i = 0u; i < 4u; i++)
        put8(app_valve_switch_ons(i));
    put8(app_flags());
    w = tel.crc;   /* CRC over LEN and payload, sent low byte first */
    uartq_push((uint8_t)w);
    uartq_push((uint8_t)(w >> 8));
}

uint8_t telemetry_overflowed(void)
{
    return tel.overflowed;
}

uint8_t telemetry_ram_bytes(void)
{
    return (uint8_t)sizeof tel;
}
