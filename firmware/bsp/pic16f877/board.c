/* board.c - the PIC16F877 board: configuration word, port set-up, Timer2 fast-tick interrupt,
 * the 1 kHz control tick in the main loop, ADC, USART and the EEPROM parameter block.
 *
 * Time budget (docs/pic.md): the ISR runs every BOARD_FAST_TICK_TCY = 500 cycles and its
 * worst case is measured in gpsim by tools/pic/resources.py; the main loop gets the rest. */
#include "app.h"
#include "board.h"
#include "fwconfig.h"
#include "sfr.h"
#include "telemetry.h"
#include "uartq.h"
#include "valves.h"

/* Configuration word (0x2007): HS oscillator, watchdog on, power-up timer on, brown-out reset
 * on, low-voltage programming off (RB3 is plain I/O), no code or data protection, debugger off.
 * = _HS_OSC & _WDT_ON & _PWRTE_ON & _BODEN_ON & _LVP_OFF & _CPD_OFF & _WRT_ENABLE_ON &
 *   _DEBUG_OFF & _CP_OFF of gputils' p16f877.inc. The watchdog (18 ms x 16 prescaler, at
 * least 112 ms) resets a hung program into the safe valve state: every pin an input, the
 * valve drivers' pull-downs turn all four valves off. */
static __code uint16_t __at(0x2007) config_word = 0x3F76;

/* The board's timing rests on these; a change of FAST_TICK_HZ must still fit Timer2. */
typedef char check_fast_tick_fits_tmr2[(BOARD_FAST_TICK_TCY % BOARD_TMR2_PRESCALE == 0ul &&
                                        BOARD_FAST_TICK_TCY / BOARD_TMR2_PRESCALE <= 256ul)
                                           ? 1 : -1];
typedef char check_control_divides[(FAST_TICK_HZ % CONTROL_TICK_HZ == 0u) ? 1 : -1];
/* The pins are wired in signal-bit order (board.h): RB0-RB2 = IN_*, RC0-RC3 = VALVE_*. */
typedef char check_pins_are_signal_bits[(BOARD_SWITCH_MASK == IN_MASK &&
                                         BOARD_VALVE_MASK == VALVE_MASK) ? 1 : -1];

/* Only Timer2 can interrupt, so there is no source to test. app_fast_tick is two calls deep;
 * nothing it calls is called from the main loop (tools/pic/resources.py checks that SDCC's
 * static locals are not shared). */
static void isr(void) __interrupt 0
{
    PIR1 &= (uint8_t)~PIR1_TMR2IF;
    app_fast_tick(PORTD);
}

static void ports_init(void)
{
    PORTA = 0u;
    PORTB = 0u;
    PORTC = 0u;               /* valves off before the pins become outputs */
    PORTE = 0u;
    ADCON1 = (uint8_t)(ADCON1_ADFM | ADCON1_PCFG_AN0_ONLY);
    TRISA = 0x01u;            /* RA0/AN0 gyro in; RA1-RA5 unused, driven low */
    TRISB = BOARD_SWITCH_MASK;/* RB0-RB2 switches in; RB3-RB7 unused (RB6/RB7 are ICSP) */
    TRISC = 0x80u;            /* RC0-RC3 valves out, RC6 TX (USART drives it), RC7 RX in */
    TRISD = 0xFFu;            /* RD0-RD7 encoder channels in; PSPMODE (TRISE bit 4) stays 0 */
    TRISE = 0x00u;            /* RE0-RE2 unused, driven low */
    /* Weak pull-ups on PORTB (RBPU = 0); prescaler to the watchdog, 1:16. */
    OPTION_REG = (uint8_t)(OPTION_PSA_WDT | OPTION_PS_1_16);
}

static void adc_init(void)
{
    /* TAD = 32 / 20 MHz = 1.6 us, the data sheet's minimum; AN0 stays selected, so the
     * hold capacitor tracks the gyro between conversions (acquisition needs ~20 us). */
    ADCON0 = (uint8_t)(ADCON0_ADCS_FOSC32 | ADCON0_ADON);
}

static uint16_t adc_result(void)
{
    return (uint16_t)(((uint16_t)ADRESH << 8) | ADRESL);
}

static void uart_init(void)
{
    SPBRG = BOARD_SPBRG;
    TXSTA = (uint8_t)(TXSTA_TXEN | TXSTA_BRGH);
    RCSTA = RCSTA_SPEN;       /* serial port on: RC6 becomes TX */
}

static void timer_init(void)
{
    TMR2 = 0u;
    PR2 = BOARD_PR2;
    T2CON = (uint8_t)(T2CON_TMR2ON | T2CON_PRESCALE_4);   /* postscaler 1:1 */
    PIR1 &= (uint8_t)~PIR1_TMR2IF;
    PIE1 = PIE1_TMR2IE;
    INTCON = (uint8_t)(INTCON_GIE | INTCON_PEIE);
}

/* The USART can take the next byte: its shift register is empty (TRMT). Writing TXREG only
 * then gives up the second byte of buffering (TXIF alone would allow a write while a byte is
 * still shifting out): a 37-byte frame takes 6.5 ms of its 20, 12 ms under the worst-case
 * encoder load (docs/pic.md). It avoids a race in gpsim (0.31), where the image is tested: a
 * byte written to TXREG within a cycle of the previous byte's last bit is never moved into
 * the shift register, TXIF stays clear with the shift register idle (TXSTA 0x26, PIR1 0x40)
 * and, with a TXIF test, telemetry stopped for good. On the chip TRMT set means TXREG is
 * empty (a waiting byte is loaded in the next cycle), so the test is right there too. */
static uint8_t uart_ready(void)
{
    return (uint8_t)((TXSTA & TXSTA_TRMT) != 0u);
}

#ifdef ML_TEST_OVERRUN_AT_MS
/* Test image only (tests/test_pic_loop.py builds it): control tick ML_TEST_OVERRUN_AT_MS burns
 * about 1.5 ms more, so the overrun flag and the watchdog's reaction can be seen. */
static void test_burn(void)
{
    volatile uint16_t n;
    if (app_tick_ms() != (uint32_t)ML_TEST_OVERRUN_AT_MS)
        return;
    for (n = 0u; n < 160u; n++) {
    }
}
#endif

/* One 1 kHz control tick. The ADC result is the conversion started one tick ago (19 us of
 * the 1000), so no cycle is spent waiting for it. */
static void control_tick(void)
{
    uint16_t adc = adc_result();
    ADCON0 |= ADCON0_GO;
    app_control_tick((uint8_t)(~PORTB & BOARD_SWITCH_MASK), adc);
    PORTC = (uint8_t)(valves_byte() & BOARD_VALVE_MASK);
#ifdef ML_TEST_OVERRUN_AT_MS
    test_burn();
#endif
}

void main(void)
{
    static params_t stored;   /* static: the PIC has no room for it on a stack frame */

    ports_init();
    adc_init();
    uart_init();
    app_init(eeprom_load_params(&stored), PORTD);
    ADCON0 |= ADCON0_GO;      /* a first conversion for the first control tick */
    timer_init();
    for (;;) {
        /* After a control tick overran its 1 ms the watchdog is fed no more: within 112-288 ms
         * it resets the chip into the safe state (every pin an input, the valves off; the
         * frames until then carry the flag). Late valve timing is no gait to go on with. */
        if ((telemetry_flags() & FLAG_CONTROL_OVERRUN) == 0u)
            __asm clrwdt __endasm;
        while (app_control_due())
            control_tick();
        if (uart_ready() && uartq_count() != 0u)
            TXREG = uartq_pop();
    }
}
