/* sfr.c - the one definition of each special function register declared in sfr.h, at the
 * same data-sheet address (generated from sfr.h; keep the two lists identical). */
#include "sfr.h"

__sfr __at(0x000) INDF;
__sfr __at(0x002) PCL;
__sfr __at(0x003) STATUS;
__sfr __at(0x004) FSR;
__sfr __at(0x005) PORTA;
__sfr __at(0x006) PORTB;
__sfr __at(0x007) PORTC;
__sfr __at(0x008) PORTD;
__sfr __at(0x009) PORTE;
__sfr __at(0x00A) PCLATH;
__sfr __at(0x00B) INTCON;
__sfr __at(0x00C) PIR1;
__sfr __at(0x011) TMR2;
__sfr __at(0x012) T2CON;
__sfr __at(0x018) RCSTA;
__sfr __at(0x019) TXREG;
__sfr __at(0x01E) ADRESH;
__sfr __at(0x01F) ADCON0;
__sfr __at(0x081) OPTION_REG;
__sfr __at(0x085) TRISA;
__sfr __at(0x086) TRISB;
__sfr __at(0x087) TRISC;
__sfr __at(0x088) TRISD;
__sfr __at(0x089) TRISE;
__sfr __at(0x08C) PIE1;
__sfr __at(0x08E) PCON;
__sfr __at(0x092) PR2;
__sfr __at(0x098) TXSTA;
__sfr __at(0x099) SPBRG;
__sfr __at(0x09E) ADRESL;
__sfr __at(0x09F) ADCON1;
__sfr __at(0x10C) EEDATA;
__sfr __at(0x10D) EEADR;
__sfr __at(0x18C) EECON1;
__sfr __at(0x18D) EECON2;
