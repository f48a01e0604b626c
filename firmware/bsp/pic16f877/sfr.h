/* sfr.h - the PIC16F877 special function registers this board uses, declared by their
 * addresses in the data sheet (DS30292, table 2-1), and the bits it uses.
 *
 * SDCC's device headers are non-free and not installed here, so the registers are declared
 * with __at(address); sfr.c holds the one definition of each (the SDCC runtime library also
 * links against INDF, PCL, STATUS, FSR and PCLATH by name). SDCC emits BANKSEL itself, so the
 * bank of each register (address bits 7-8) needs no care in C. */
#ifndef SFR_H
#define SFR_H

#include <stdint.h>

/* bank 0 */
extern __sfr __at(0x000) INDF;
extern __sfr __at(0x002) PCL;
extern __sfr __at(0x003) STATUS;
extern __sfr __at(0x004) FSR;
extern __sfr __at(0x005) PORTA;
extern __sfr __at(0x006) PORTB;
extern __sfr __at(0x007) PORTC;
extern __sfr __at(0x008) PORTD;
extern __sfr __at(0x009) PORTE;
extern __sfr __at(0x00A) PCLATH;
extern __sfr __at(0x00B) INTCON;
extern __sfr __at(0x00C) PIR1;
extern __sfr __at(0x011) TMR2;
extern __sfr __at(0x012) T2CON;
extern __sfr __at(0x018) RCSTA;
extern __sfr __at(0x019) TXREG;
extern __sfr __at(0x01E) ADRESH;
extern __sfr __at(0x01F) ADCON0;
/* bank 1 */
extern __sfr __at(0x081) OPTION_REG;
extern __sfr __at(0x085) TRISA;
extern __sfr __at(0x086) TRISB;
extern __sfr __at(0x087) TRISC;
extern __sfr __at(0x088) TRISD;
extern __sfr __at(0x089) TRISE;
extern __sfr __at(0x08C) PIE1;
extern __sfr __at(0x08E) PCON;
extern __sfr __at(0x092) PR2;
extern __sfr __at(0x098) TXSTA;
extern __sfr __at(0x099) SPBRG;
extern __sfr __at(0x09E) ADRESL;
extern __sfr __at(0x09F) ADCON1;
/* bank 2 */
extern __sfr __at(0x10C) EEDATA;
extern __sfr __at(0x10D) EEADR;
/* bank 3 */
extern __sfr __at(0x18C) EECON1;
extern __sfr __at(0x18D) EECON2;

/* INTCON */
#define INTCON_GIE 0x80u
#define INTCON_PEIE 0x40u
/* PIR1 / PIE1 */
#define PIR1_TXIF 0x10u
#define PIR1_TMR2IF 0x02u
#define PIE1_TMR2IE 0x02u
/* T2CON: TOUTPS3:0 = bits 6-3, TMR2ON = bit 2, T2CKPS1:0 = bits 1-0 (00 = 1:1, 01 = 1:4) */
#define T2CON_TMR2ON 0x04u
#define T2CON_PRESCALE_4 0x01u
/* TXSTA / RCSTA */
#define TXSTA_TXEN 0x20u
#define TXSTA_BRGH 0x04u
#define TXSTA_TRMT 0x02u   /* transmit shift register empty (read only) */
#define RCSTA_SPEN 0x80u
/* ADCON0: ADCS1:0 = bits 7-6, CHS2:0 = bits 5-3, GO/DONE = bit 2, ADON = bit 0 */
#define ADCON0_ADCS_FOSC32 0x80u
#define ADCON0_GO 0x04u
#define ADCON0_ADON 0x01u
/* ADCON1: ADFM = bit 7 (right-justified), PCFG3:0 = bits 3-0 */
#define ADCON1_ADFM 0x80u
#define ADCON1_PCFG_AN0_ONLY 0x0Eu   /* RA0/AN0 analog, every other A/E pin digital */
/* OPTION_REG: RBPU = bit 7 (0 = PORTB weak pull-ups on), PSA = bit 3, PS2:0 = bits 2-0 */
#define OPTION_RBPU 0x80u
#define OPTION_PSA_WDT 0x08u
#define OPTION_PS_1_16 0x04u         /* with PSA = WDT: WDT period x 16 */
/* EECON1 */
#define EECON1_EEPGD 0x80u
#define EECON1_WREN 0x04u
#define EECON1_WR 0x02u
#define EECON1_RD 0x01u

#endif
