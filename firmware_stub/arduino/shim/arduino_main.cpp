// Stand-in for the Arduino core's main(), which is not installed here: lets `make avr` link
// ultrasonic_ring.ino the way the IDE would (compiled as C++, ARDUINO defined) to prove the
// sketch entry points build against the C sources. Not part of the sketch itself.
void setup();
void loop();

int main()
{
    setup();
    for (;;) {
        loop();
    }
}
