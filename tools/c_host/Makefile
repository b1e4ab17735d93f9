PYCONFIG ?= python3-config
CFLAGS ?= -O2 -Wall -Wextra
host: host.c
	$(CC) $(CFLAGS) -o $@ host.c -Wl,--no-as-needed $$($(PYCONFIG) --ldflags --embed) -ldl
clean:
	rm -f host
