# Build the example hosts against an emitted model.
#   lagrange2c emit ../polytrope_2d.toml -o model      # writes model/polytrope_2d.{h,c}
#   make MODEL=polytrope_2d MODEL_DIR=model [CC=clang CXX=clang++] [OPENMP=1]
#   ./host_c state_2d.txt 1e-3 20
# Set HAS_PRESSURE=0 for a model without internal energy (no pressure/du_dt arrays).
MODEL ?= polytrope_2d
MODEL_DIR ?= model
HAS_PRESSURE ?= 1
CC ?= cc
CXX ?= c++
ifeq ($(origin FC),default)
FC = gfortran
endif
CFLAGS ?= -O2 -Wall -Wextra -pedantic
CXXFLAGS ?= -O2 -Wall -Wextra -pedantic
FFLAGS ?= -O2 -Wall

MODEL_UPPER := $(shell echo $(MODEL) | tr a-z A-Z)
MODEL_DIM := $(shell sed -n 's/^\#define $(MODEL_UPPER)_DIMENSION //p' $(MODEL_DIR)/$(MODEL).h)
SELECT = -I. -I$(MODEL_DIR) -DMODEL_NAME=$(MODEL) -DMODEL_UPPER=$(MODEL_UPPER) \
         -DMODEL_HAS_PRESSURE=$(HAS_PRESSURE)
FSELECT = -DMODEL_DIM=$(MODEL_DIM) -DMODEL_HAS_PRESSURE=$(HAS_PRESSURE) \
          -DMODEL_EVALUATE='"$(MODEL)_evaluate"' -DMODEL_ERROR_STRING='"$(MODEL)_error_string"'
ifeq ($(OPENMP),1)
OMP = -fopenmp
endif
LIBS = -lm $(OMP)

all: host_c host_cpp

$(MODEL).o: $(MODEL_DIR)/$(MODEL).c $(MODEL_DIR)/$(MODEL).h
	$(CC) -std=c99 $(CFLAGS) $(OMP) -c $< -o $@

host_c: host.c model_select.h $(MODEL).o
	$(CC) -std=c99 $(CFLAGS) $(SELECT) host.c $(MODEL).o -o $@ $(LIBS)

host_cpp: host.cpp model_select.h $(MODEL).o
	$(CXX) -std=c++11 $(CXXFLAGS) $(SELECT) host.cpp $(MODEL).o -o $@ $(LIBS)

host_f90: host.F90 $(MODEL).o
	$(FC) -std=f2008 $(FFLAGS) $(FSELECT) host.F90 $(MODEL).o -o $@ $(LIBS)

clean:
	rm -f host_c host_cpp host_f90 $(MODEL).o model.mod

.PHONY: all clean
