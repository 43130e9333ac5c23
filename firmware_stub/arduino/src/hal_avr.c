/* ring_hal.h on an ATmega2560 (Arduino Mega 2560) with avr-libc only.
 *
 * Pins (Arduino Mega names), sensor i:
 *   i = 0..7   trigger PA0..PA7 (D22..D29)   echo PB0..PB7 (D53, D52, D51, D50, D10..D13;
 *                                                           pin-change PCINT0..7)
 *   i = 8..11  trigger PC0..PC3 (D37..D34)   echo PD0..PD3 (D21, D20, D19, D18;
 *                                                           external INT0..3, any edge)
 * Timer1 runs free at F_CPU/64 (4 us ticks) as the microsecond clock; the echo interrupts
 * time-stamp edges against it; USART0 (the USB port on a Mega) sends the stream from an
 * interrupt-driven ring buffer. Timer0 and the Arduino core's Serial are left alone so the
 * same file also links under the Arduino core (the .ino does not use Serial).
 *
 * Why not PORTK (A8..A15, PCINT16..23) for the echoes: it would do on the chip, but simavr
 * models pin-change interrupts on PORTB only, and the simulated run of this very image
 * (simavr/ring_simavr.c) is how this HAL is tested without a board. */
#ifdef __AVR__

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/delay.h>

#include "ring_config.h"
#include "ring_hal.h"

#if F_CPU != 16000000UL
#error "hal_avr.c: the 4 us Timer1 tick assumes F_CPU = 16 MHz"
#endif
#if RING_SENSOR_COUNT > 12
#error "hal_avr.c wires at most 12 sensors (8 pin-change + 4 external interrupts)"
#endif

#define PCINT_SENSORS 8 /* sensors 0..7 on PORTB, the rest on INT0.. */

#define TRIGGER_PULSE_US 12   /* HC-SR04 wants >= 10 us */
#define TX_SIZE          256u /* uint8_t indices wrap exactly at the end */

static volatile uint32_t timer_overflows;
static volatile uint32_t echo_rise_us[RING_MAX_SENSORS];
static volatile uint32_t echo_width_us[RING_MAX_SENSORS];
static volatile uint16_t echo_armed; /* triggered, pulse not yet complete */
static volatile uint16_t echo_high;  /* pulse started */
static volatile uint16_t echo_done;  /* pulse complete, width valid */
static uint8_t last_pinb;

static volatile uint8_t tx_buf[TX_SIZE];
static volatile uint8_t tx_head; /* written by the main loop */
static volatile uint8_t tx_tail; /* advanced by the UDRE interrupt */

/* With interrupts off: Timer1 ticks as microseconds, wrapping at 2^32 (2^14 overflows of
 * 2^16 ticks of 4 us). */
static uint32_t micros_locked(void)
{
    uint16_t ticks = TCNT1;
    uint32_t overflows = timer_overflows;
    /* An overflow that happened after interrupts went off has not been counted yet. */
    if ((TIFR1 & _BV(TOV1)) && ticks < 0x8000u) {
        overflows++;
    }
    return (overflows << 18) | ((uint32_t)ticks << 2);
}

ISR(TIMER1_OVF_vect)
{
    timer_overflows++;
}

/* Kept short: while it runs, edges on other sensors wait, and their time stamps (so their
 * distances) are off by that wait. Hence locals for the volatile masks and walking bits
 * instead of variable shifts, which are loops on an AVR. */
static void echo_edges(uint8_t first_sensor, uint8_t pins, uint8_t changed, uint32_t now)
{
    uint16_t armed = echo_armed, high = echo_high, done = echo_done;
    uint16_t bit = (uint16_t)(1u << first_sensor);
    uint8_t i = first_sensor;
    for (uint8_t m = 1; changed != 0; m = (uint8_t)(m << 1), bit = (uint16_t)(bit << 1), i++) {
        if (!(changed & m)) {
            continue;
        }
        changed = (uint8_t)(changed & ~m);
        if (!(armed & bit)) {
            continue; /* not triggered, or this trigger's pulse is already measured */
        }
        if (pins & m) {
            echo_rise_us[i] = now;
            high |= bit;
        } else if (high & bit) {
            echo_width_us[i] = now - echo_rise_us[i];
            high = (uint16_t)(high & ~bit);
            done |= bit;
            armed = (uint16_t)(armed & ~bit);
        }
    }
    echo_armed = armed;
    echo_high = high;
    echo_done = done;
}

ISR(PCINT0_vect)
{
    uint32_t now = micros_locked();
    uint8_t pins = PINB;
    uint8_t changed = (uint8_t)(pins ^ last_pinb);
    last_pinb = pins;
    echo_edges(0, pins, changed, now);
}

/* INTn fires on any edge of PDn; the pin's level says which edge it was. */
#define EXT_ECHO_ISR(n)                                                                            \
    ISR(INT##n##_vect)                                                                             \
    {                                                                                              \
        uint32_t now = micros_locked();                                                            \
        echo_edges(PCINT_SENSORS + (n), (uint8_t)((PIND >> (n)) & 1u), 1u, now);                   \
    }
EXT_ECHO_ISR(0)
EXT_ECHO_ISR(1)
EXT_ECHO_ISR(2)
EXT_ECHO_ISR(3)

ISR(USART0_UDRE_vect)
{
    if (tx_tail != tx_head) {
        UDR0 = tx_buf[tx_tail];
        tx_tail = (uint8_t)(tx_tail + 1u);
    } else {
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
    }
}

void hal_init(uint32_t baud)
{
    cli();
    uint16_t mask = (uint16_t)((1ul << RING_SENSOR_COUNT) - 1ul);
    uint8_t low = (uint8_t)(mask & 0xFFu), high = (uint8_t)(mask >> 8);
    /* Triggers are outputs driven low; echoes inputs without pull-ups (HC-SR04 drives). */
    PORTA &= (uint8_t)~low;
    DDRA |= low;
    PORTC &= (uint8_t)~high;
    DDRC |= high;
    DDRB &= (uint8_t)~low;
    PORTB &= (uint8_t)~low;
    DDRD &= (uint8_t)~high;
    PORTD &= (uint8_t)~high;

    TCCR1A = 0;
    TCCR1B = _BV(CS11) | _BV(CS10); /* F_CPU / 64 */
    TCNT1 = 0;
    TIFR1 = _BV(TOV1);
    TIMSK1 = _BV(TOIE1);

    last_pinb = PINB;
    PCMSK0 = low;
    PCIFR = _BV(PCIF0);
    if (low) {
        PCICR |= _BV(PCIE0);
    }
    /* ISCn1:0 = 01: any logical change on INTn. */
    EICRA = _BV(ISC00) | _BV(ISC10) | _BV(ISC20) | _BV(ISC30);
    EIFR = high;
    EIMSK |= high;

    /* U2X: UBRR = F_CPU / (8 baud) - 1, rounded. At 16 MHz 230400 gives UBRR 8, i.e.
     * 222222 baud (-3.5 %): fine through the Mega's 16 MHz USB bridge, which makes the same
     * error; use 250000 or 500000 (exact) with other adapters. */
    uint32_t ubrr = (F_CPU + 4ul * baud) / (8ul * baud) - 1ul;
    /* U2X before UBRR: the chip does not care, but simavr fixes the baud rate when UBRR is
     * written and would otherwise run the line at half speed. */
    UCSR0A = _BV(U2X0);
    UBRR0H = (uint8_t)(ubrr >> 8);
    UBRR0L = (uint8_t)ubrr;
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); /* 8N1 */
    UCSR0B = _BV(TXEN0);
    sei();
}

uint32_t hal_micros(void)
{
    uint8_t sreg = SREG;
    cli();
    uint32_t now = micros_locked();
    SREG = sreg;
    return now;
}

void hal_trigger(uint16_t mask)
{
    uint8_t sreg = SREG;
    cli();
    echo_armed |= mask;
    echo_high &= (uint16_t)~mask;
    echo_done &= (uint16_t)~mask;
    SREG = sreg;
    PORTA |= (uint8_t)(mask & 0xFFu);
    PORTC |= (uint8_t)(mask >> 8);
    _delay_us(TRIGGER_PULSE_US);
    PORTA &= (uint8_t) ~(mask & 0xFFu);
    PORTC &= (uint8_t) ~(mask >> 8);
}

ring_echo_status hal_echo(uint8_t sensor, uint32_t *width_us)
{
    uint16_t bit = (uint16_t)(1u << sensor);
    ring_echo_status status = RING_ECHO_NONE;
    uint8_t sreg = SREG;
    cli();
    if (echo_done & bit) {
        *width_us = echo_width_us[sensor];
        status = RING_ECHO_DONE;
    } else if (echo_high & bit) {
        status = RING_ECHO_HIGH;
    }
    /* This trigger's capture is over; a late edge must not land in the next one. */
    echo_armed &= (uint16_t)~bit;
    SREG = sreg;
    return status;
}

uint16_t hal_serial_room(void)
{
    uint8_t used = (uint8_t)(tx_head - tx_tail);
    return (uint16_t)(TX_SIZE - 1u - used);
}

void hal_serial_write(const uint8_t *data, uint16_t len)
{
    for (uint16_t k = 0; k < len; k++) {
        tx_buf[tx_head] = data[k];
        tx_head = (uint8_t)(tx_head + 1u);
    }
    UCSR0B |= _BV(UDRIE0);
}

#endif /* __AVR__ */
