// roadbench leaderboard page: sortable tables, row filters, the profile of a saved
// estimate. The project's own code (MIT, like roadbench); no library, no network.
(function(){
function key(td){var v=td.getAttribute('data-v');if(v===null)v=td.textContent.trim();
 var x=parseFloat(v);return (v!==''&&isFinite(x)&&String(x)!=='NaN'&&/^[-+0-9.eE]+$/.test(v))?x:v;}
function sortBy(th){var table=th.closest('table'),tb=table.tBodies[0];
 var i=Array.prototype.indexOf.call(th.parentNode.children,th);
 var asc=th.getAttribute('aria-sort')!=='ascending';
 table.querySelectorAll('th').forEach(function(h){h.removeAttribute('aria-sort');});
 th.setAttribute('aria-sort',asc?'ascending':'descending');
 var rows=Array.prototype.slice.call(tb.rows);
 rows.sort(function(a,b){var x=key(a.cells[i]),y=key(b.cells[i]);
  var xe=(x===''),ye=(y==='');if(xe||ye)return xe-ye;
  if(typeof x==='number'&&typeof y==='number')return asc?x-y:y-x;
  if(typeof x==='number')return -1;if(typeof y==='number')return 1;
  return asc?String(x).localeCompare(y):String(y).localeCompare(x);});
 rows.forEach(function(r){tb.appendChild(r);});}
function sortable(t){t.querySelectorAll('thead th').forEach(function(th){
 th.classList.add('s');th.title='click to sort';th.addEventListener('click',function(){sortBy(th);});});}
document.querySelectorAll('table.sortable').forEach(sortable);
if(!document.getElementById('rows-data'))return;  // a season page: aggregates only
var data=JSON.parse(document.getElementById('rows-data').textContent);
var est=JSON.parse(document.getElementById('estimates-data').textContent);
var cols=data.columns,num=data.numeric,tb=document.querySelector('#rows tbody');
function fmt(v,j){if(v===null)return '';if(num[j])return Number(v).toPrecision(4).replace(/\.?0+(e|$)/,'$1');return String(v);}
data.rows.forEach(function(r){var tr=document.createElement('tr');
 r.forEach(function(v,j){var td=document.createElement('td');td.textContent=fmt(v,j);
  if(v!==null&&num[j])td.setAttribute('data-v',v);
  td.className=cols[j]==='error'?'err':(num[j]?'':'t n');tr.appendChild(td);});
 tr.addEventListener('click',function(){show(tr,r);});tb.appendChild(tr);});
var sels=document.querySelectorAll('.filters select'),txt=document.getElementById('f-scenario');
function apply(){var n=0;Array.prototype.forEach.call(tb.rows,function(tr){var ok=true;
 sels.forEach(function(s){var j=cols.indexOf(s.name);if(s.value!==''&&tr.cells[j].textContent!==s.value)ok=false;});
 if(txt.value&&tr.cells[cols.indexOf('scenario')].textContent.indexOf(txt.value)<0)ok=false;
 tr.hidden=!ok;n+=ok;});document.getElementById('rows-count').textContent=n+' of '+tb.rows.length+' rows';}
sels.forEach(function(s){s.addEventListener('change',apply);});txt.addEventListener('input',apply);apply();
function show(tr,r){tb.querySelectorAll('tr.pick').forEach(function(x){x.classList.remove('pick');});
 tr.classList.add('pick');var k=r[0]+'|'+r[1],box=document.getElementById('profile');
 var e=est[k];if(!e){box.textContent='No saved estimate of '+r[0]+' on '+r[1]+
  (Object.keys(est).length?'.':' (run with --save-estimates to keep them).');return;}
 var W=900,H=260,L=60,B=34,x=e.x,ys=[e.front,e.rear],lo=Infinity,hi=-Infinity;
 ys.forEach(function(y){y.forEach(function(v){lo=Math.min(lo,v);hi=Math.max(hi,v);});});
 if(hi===lo){hi+=1e-6;lo-=1e-6;}
 var X=function(v){return L+(v-x[0])/(x[x.length-1]-x[0]||1)*(W-L-10);},
     Y=function(v){return H-B-(v-lo)/(hi-lo)*(H-B-10);};
 var s='<svg viewBox="0 0 '+W+' '+H+'" width="'+W+'" role="img" aria-label="estimated profile">';
 [['#1f77b4',''],['#d62728','5,3']].forEach(function(c,w){s+='<polyline fill="none" stroke="'+c[0]+
  '" stroke-dasharray="'+c[1]+'" points="'+x.map(function(v,i){return X(v).toFixed(1)+','+Y(ys[w][i]).toFixed(1);}).join(' ')+'"/>';});
 s+='<text x="'+L+'" y="'+(H-6)+'">distance '+x[0].toFixed(0)+' to '+x[x.length-1].toFixed(0)+' m</text>';
 s+='<text x="4" y="14">'+(hi*1e3).toPrecision(3)+' mm</text><text x="4" y="'+(H-B)+'">'+(lo*1e3).toPrecision(3)+' mm</text>';
 s+='<text x="'+(W-330)+'" y="14" fill="#1f77b4">front wheel (solid)</text><text x="'+(W-170)+'" y="14" fill="#d62728">rear wheel (dashed)</text></svg>';
 box.innerHTML='<p>Estimated road profile of <b>'+r[0].replace(/</g,'&lt;')+'</b> on '+r[1]+' (elevation, mm, against distance, m).</p>'+s;}
})();
