# synthetic message exercising every type-id family
uint8 CONST_A = 1
string<=10 s
string<=5[3] sa
string<=7[<=2] sb
int32[<=4] bs
float32[] us
char c
byte b
wstring w
wstring<=3 wb
std_msgs/Header[<=2] hs
Empty[] es
bool[2] fa
int64 d 42
