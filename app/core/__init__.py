"""The foundation every layer may use: the data folder, atomic files, real-time
timers, signals as events, lazy package exports, the roots of Trotter's exceptions
(``errors``). It imports nothing else of Trotter's."""
